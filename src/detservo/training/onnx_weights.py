"""Training weights back out of an exported model: fine-tune a shipped ONNX file.

Export folds every BatchNorm into the convolution before it. For a convolution
z = W x + b followed by BatchNorm with statistics (mu, s^2), scale g, shift beta and
epsilon e, the graph holds

    W' = W g / sqrt(s^2 + e)        b' = beta + (b - mu) g / sqrt(s^2 + e)

and computes y = W' x + b'. The unfolded form is not unique: any statistics (m, v)
with g = sqrt(v + e) and beta = b' + m give, in eval mode,

    BN(W' x) = g (W' x - m) / sqrt(v + e) + beta = W' x + b'

exactly. We choose (m, v) as the per-channel mean and (biased) variance of W' x over
calibration images of the data about to be trained on. In train mode BatchNorm then
normalises with batch statistics close to (m, v), so the first training step starts
from the shipped model's function rather than from a rescaled one; on the calibration
batch itself the train-mode and eval-mode outputs are equal.

Convolutions are matched to the torchvision module they were exported from by their
ONNX node name (``/backbone/features.0/features.0.1/block/block.0/block.0.0/Conv`` is
``backbone.features.0.1.block.0.0``), checked by shape; a module the graph calls more than
once (a head shared by the pyramid levels: ``conv.0_1``, ``conv.0_2``) must hold one
weight. GroupNorm (exported as InstanceNormalization, then a Mul by its scale and an Add
of its shift) is read back from those constants. Every parameter of the model must be
given by the graph. The rebuilt model is then held to the ONNX file on the calibration
images: an ``ssd-raw`` or ``points-raw`` graph's decoded boxes and class scores, a
``torchvision-full`` graph's detections after its NMS, must match onnxruntime's.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from detservo.errors import DetservoError

BOX_TOL_PX = 0.05
"""Largest decoded-box difference (input pixels) allowed between rebuilt model and ONNX."""
SCORE_TOL = 1e-4
"""Largest class-probability difference allowed between rebuilt model and ONNX."""


@dataclass
class Unfolded:
    """What :func:`unfold_onnx` rebuilt: counts and the parity it reached."""

    convolutions: int
    batchnorms: int
    images: int
    max_box_diff_px: float
    max_score_diff: float

    def describe(self) -> str:
        return (
            f"{self.convolutions} convolutions, {self.batchnorms} BatchNorm layers unfolded "
            f"on {self.images} images; against the ONNX graph: boxes within "
            f"{self.max_box_diff_px:.2g} px, scores within {self.max_score_diff:.2g}"
        )


REPEAT_SUFFIX = re.compile(r"_\d+$")
"""The exporter's mark on the second and later calls of one module (``bbox_reg_2``)."""

WRAPPER = {"ssd-raw": "", "points-raw": "", "torchvision-full": "model"}
"""Scope of the detector inside each graph kind's traced module (``FullGraph.model``; the
raw graphs call the detector's parts, not the detector)."""


def module_path(node_name: str, wrapper: str = "") -> str:
    """Torch module path of an exported node: each scope either names a child or extends
    the previous scope's dotted name (``features.0`` -> ``features.0.1``); a repeated
    call's suffix is dropped, and so is the leading ``wrapper`` scope."""
    scopes = [REPEAT_SUFFIX.sub("", s) for s in node_name.split("/")[:-1] if s]
    if wrapper and scopes[:1] == [wrapper]:
        scopes = scopes[1:]
    path: list[str] = []
    for s in scopes:
        if path and s.startswith(path[-1] + "."):
            path[-1] = s
        else:
            path.append(s)
    return ".".join(path)


def _following_batchnorm(model: torch.nn.Module, conv_path: str):
    """The BatchNorm right after the convolution at ``conv_path`` in its Sequential, or None."""
    parent_path, _, index = conv_path.rpartition(".")
    if not index.isdigit():
        return None, None
    parent = model.get_submodule(parent_path) if parent_path else model
    if not isinstance(parent, torch.nn.Sequential) or int(index) + 1 >= len(parent):
        return None, None
    nxt = parent[int(index) + 1]
    if isinstance(nxt, torch.nn.modules.batchnorm._BatchNorm):
        return nxt, f"{parent_path}.{int(index) + 1}"
    return None, None


def _constants(graph) -> dict[str, np.ndarray]:
    """The graph's initializers by name, and the outputs of Identity nodes on them (the
    exporter's way of sharing one constant between repeated calls)."""
    from onnx import numpy_helper

    init = {t.name: numpy_helper.to_array(t) for t in graph.initializer}
    for node in graph.node:
        if node.op_type == "Identity" and node.input[0] in init:
            init[node.output[0]] = init[node.input[0]]
    return init


def _conv_tensors(
    graph, init: dict[str, np.ndarray], where: Path
) -> list[tuple[str, np.ndarray, np.ndarray | None]]:
    """(node name, weight, bias or None) of every Conv node; ``init``: :func:`_constants`."""
    convs = []
    for node in graph.node:
        if node.op_type != "Conv":
            continue
        if len(node.input) < 2 or node.input[1] not in init:
            raise DetservoError(f"Conv node {node.name} has no constant weight", where=where)
        bias = init.get(node.input[2]) if len(node.input) > 2 else None
        convs.append((node.name, init[node.input[1]], bias))
    return convs


def _groupnorm_tensors(
    graph, init: dict[str, np.ndarray], where: Path
) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """(node name, scale, shift) of every exported GroupNorm: the constant factor of the
    first Mul after its InstanceNormalization (through reshapes) and the constant term of
    the Add after that Mul; ``init``: :func:`_constants`."""
    consumers: dict[str, list] = {}
    for node in graph.node:
        for name in node.input:
            consumers.setdefault(name, []).append(node)

    def next_op(node, op_type):
        while True:
            after = consumers.get(node.output[0], [])
            if len(after) != 1:
                return None
            node = after[0]
            if node.op_type == op_type:
                return node
            if node.op_type != "Reshape":
                return None

    def constant(node):
        found = [init[i] for i in node.input if i in init] if node is not None else []
        return found[0].reshape(-1) if len(found) == 1 else None

    norms = []
    for node in graph.node:
        if node.op_type != "InstanceNormalization":
            continue
        mul = next_op(node, "Mul")
        add = next_op(mul, "Add") if mul is not None else None
        scale, shift = constant(mul), constant(add)
        if scale is None or shift is None:
            raise DetservoError(
                f"{node.name}: no constant scale and shift after it (not a GroupNorm)",
                where=where,
            )
        norms.append((node.name, scale, shift))
    return norms


Folded = list[tuple[str, torch.nn.Module, torch.Tensor]]
"""(module path, BatchNorm layer, folded bias b') of every convolution export folded."""


def load_folded_weights(
    model: torch.nn.Module, onnx_path: Path, wrapper: str = ""
) -> tuple[int, Folded]:
    """Copy every convolution's weight (and unfolded bias) and every GroupNorm's scale and
    shift of the graph into ``model`` (whose nodes sit under the scope ``wrapper``), with
    each folded BatchNorm set to the identity and the folded bias b' as its shift; returns
    the number of distinct convolutions and the folded layers."""
    import onnx

    state = model.state_dict()
    given: set[str] = set()
    folded: Folded = []
    graph = onnx.load(str(onnx_path)).graph
    init = _constants(graph)

    def submodule(node_name, kind):
        path = module_path(node_name, wrapper)
        try:
            module = model.get_submodule(path)
        except AttributeError:
            module = None
        if not isinstance(module, kind):
            raise DetservoError(
                f"node {node_name} maps to {path!r}, not a {kind.__name__} of "
                f"{type(model).__name__}",
                where=onnx_path,
            )
        return path, module

    def put(key, value: np.ndarray, shape) -> None:
        tensor = torch.from_numpy(value.copy())
        if tuple(shape) != tuple(tensor.shape):
            raise DetservoError(
                f"{key} shape {tuple(tensor.shape)} in the graph, {tuple(shape)} in the model "
                "(another class count or architecture?)",
                where=onnx_path,
            )
        if key in given and not torch.equal(state[key], tensor):
            raise DetservoError(f"{key}: two calls hold different values", where=onnx_path)
        state[key] = tensor
        given.add(key)

    convolutions = set()
    for node_name, weight, bias in _conv_tensors(graph, init, onnx_path):
        path, conv = submodule(node_name, torch.nn.Conv2d)
        repeat = f"{path}.weight" in given
        put(f"{path}.weight", weight, conv.weight.shape)
        convolutions.add(path)
        bn, bn_path = _following_batchnorm(model, path)
        b = torch.from_numpy(bias.copy()) if bias is not None else torch.zeros(weight.shape[0])
        if bn is not None:
            if conv.bias is not None:
                raise DetservoError(
                    f"{path}: a biased convolution before BatchNorm", where=onnx_path
                )
            if repeat:
                raise DetservoError(f"{path}: a folded BatchNorm called twice", where=onnx_path)
            folded.append((bn_path, bn, b))
            # identity (mean 0, variance 1 - e, scale 1) with shift b': the folded network
            state[f"{bn_path}.weight"] = torch.ones_like(b)
            state[f"{bn_path}.bias"] = b
            state[f"{bn_path}.running_mean"] = torch.zeros_like(b)
            state[f"{bn_path}.running_var"] = torch.full_like(b, 1.0 - bn.eps)
            given.update(f"{bn_path}.{k}" for k in ("weight", "bias"))
        elif conv.bias is not None:
            put(f"{path}.bias", b.numpy(), conv.bias.shape)
        elif bias is not None and np.any(bias != 0):
            raise DetservoError(f"{path}: the graph has a bias the model lacks", where=onnx_path)
    for node_name, scale, shift in _groupnorm_tensors(graph, init, onnx_path):
        path, norm = submodule(node_name, torch.nn.GroupNorm)
        put(f"{path}.weight", scale, norm.weight.shape)
        put(f"{path}.bias", shift, norm.bias.shape)
    missing = [k for k, _ in model.named_parameters() if k not in given]
    if missing:
        raise DetservoError(
            f"the graph gives no value for {len(missing)} parameters ({missing[0]}, ...)",
            where=onnx_path,
        )
    model.load_state_dict(state)
    return len(convolutions), folded


@torch.no_grad()
def unfold_batchnorm(graph: Callable, x: torch.Tensor, folded: Folded) -> None:
    """Give each folded BatchNorm the mean m and variance v of its input over the inputs
    ``x`` (N, 3, H, W), which ``graph`` takes in batches, scale sqrt(v + e) and shift
    b' + m: the same function in eval mode."""
    moments: dict[str, list[torch.Tensor]] = {p: [] for p, _, _ in folded}

    def record(path):  # per channel: count, sum, sum of squares of the BatchNorm input
        def hook(_module, inputs):
            z = inputs[0].detach().double()
            count = torch.full((z.shape[1],), z.numel() / z.shape[1], dtype=torch.float64)
            moments[path].append(torch.stack([count, z.sum((0, 2, 3)), (z * z).sum((0, 2, 3))]))

        return hook

    hooks = [bn.register_forward_pre_hook(record(p)) for p, bn, _ in folded]
    try:
        for chunk in torch.split(x, 8):
            graph(chunk)
    finally:
        for hk in hooks:
            hk.remove()
    for path, bn, b in folded:
        n, s1, s2 = torch.stack(moments[path]).sum(0)
        mean = s1 / n
        var = (s2 / n - mean * mean).clamp_min(0.0)
        bn.running_mean.copy_(mean)
        bn.running_var.copy_(var)
        bn.weight.copy_((var + bn.eps).sqrt())
        bn.bias.copy_(b.double() + mean)


@torch.no_grad()
def graph_difference(graph: torch.nn.Module, runtime, x: torch.Tensor) -> tuple[float, float]:
    """Largest |box| (input pixels) and |score| difference of ``graph`` against onnxruntime
    over the inputs ``x``, one image at a time."""
    from detservo.export.parity import raw_difference

    box_diff = score_diff = 0.0
    for chunk in x:
        ours = [t.numpy() for t in graph(chunk[None])]
        box, score = raw_difference(ours, runtime.run_graph(chunk[None].numpy()))
        box_diff, score_diff = max(box_diff, box), max(score_diff, score)
    return box_diff, score_diff


def check_trainable(card: dict, where: str | Path) -> None:
    """Refuse (one line naming ``where``) an export whose weights cannot be unfolded: a
    graph kind other than ``ssd-raw``, ``points-raw`` and ``torchvision-full``, or an
    INT8 model."""
    if card.get("graph") not in WRAPPER:
        raise DetservoError(
            f"a {card.get('graph')!r} graph cannot be trained from (ssd-raw, points-raw and "
            "torchvision-full can): start from the run's checkpoint (weights/last.pt)",
            where=where,
        )
    if card.get("quantisation"):
        raise DetservoError(
            "an INT8 model cannot be trained from; use its fp32 export", where=where
        )


def at_size(frame: np.ndarray, width: int, height: int) -> np.ndarray:
    """``frame`` (H x W x 3 uint8) resized to ``width`` x ``height`` (bilinear), or itself."""
    if frame.shape[:2] == (height, width):
        return frame
    import cv2

    return cv2.resize(frame, (width, height), interpolation=cv2.INTER_LINEAR)


def unfold_onnx(
    model: torch.nn.Module, onnx_path: str | Path, frames: Sequence[np.ndarray]
) -> Unfolded:
    """Load the weights of the export ``onnx_path`` into ``model`` (built with the card's
    model name, class count, input size and anchors), BatchNorm unfolded on the RGB uint8
    ``frames`` (module docstring). Raises DetservoError naming the file on any mismatch.

    A ``torchvision-full`` graph is held to the rebuilt model's detections at the export's
    parity floor, which :func:`~detservo.export.onnx_export.parity_with` sets on ``model``.

    The frames are first resized to the graph's input (width x height, bilinear: what the
    runtime does with any frame), so that the rebuilt model and the fixed-size graph see
    the same image whatever the dataset's frame size and orientation."""
    from detservo.export.runtime import OnnxModel

    onnx_path = Path(onnx_path)
    runtime = OnnxModel(onnx_path, score_threshold=0.0)  # checks the file against its card
    check_trainable(runtime.card, onnx_path)
    if not frames:
        raise DetservoError("no calibration images to unfold BatchNorm on", where=onnx_path)
    convolutions, folded = load_folded_weights(model, onnx_path, WRAPPER[runtime.graph])
    frames = [at_size(f, runtime.width, runtime.height) for f in frames]
    shape = (3, runtime.height, runtime.width)
    x = torch.from_numpy(np.stack([runtime.preprocess(f, "RGB").reshape(shape) for f in frames]))
    was_training = model.training
    model.eval()
    if runtime.graph in ("ssd-raw", "points-raw"):
        from detservo.export.onnx_export import raw_graph

        graph = raw_graph(model, runtime.graph, runtime.width, runtime.height)
        unfold_batchnorm(lambda chunk: [graph(image[None]) for image in chunk], x, folded)
        box_diff, score_diff = graph_difference(graph, runtime, x)
    else:
        from detservo.export.onnx_export import parity_with

        unfold_batchnorm(lambda chunk: model(list(chunk)), x, folded)
        try:
            parity = parity_with(model, runtime, frames)
        except DetservoError as exc:
            raise DetservoError(
                f"the rebuilt model does not reproduce the graph ({exc})",
                where=onnx_path,
            ) from None
        box_diff, score_diff = parity.max_box_diff, parity.max_score_diff
    model.train(was_training)
    if box_diff > BOX_TOL_PX or score_diff > SCORE_TOL:
        raise DetservoError(
            f"the rebuilt model does not reproduce the graph (boxes differ by {box_diff:.3g} px, "
            f"scores by {score_diff:.3g}; allowed {BOX_TOL_PX} px, {SCORE_TOL})",
            where=onnx_path,
        )
    return Unfolded(convolutions, len(folded), len(frames), box_diff, score_diff)
