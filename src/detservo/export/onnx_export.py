"""``detservo export``: checkpoint -> ONNX (opset 17, fixed input) + card, parity-checked.

Steps: load the checkpoint; trace the graph (:mod:`detservo.export.graph`: ``ssd-raw``
for SSD / SSDlite, ``points-raw`` for anchor-free detectors (FCOS, a model with
``points_outputs``), ``torchvision-full`` otherwise: the kind follows from the model,
:func:`graph_kind_of`) at the fixed input size; write the
contract metadata into the ONNX file (with the card's robot fields, see
:mod:`detservo.export.card`); run the ONNX model through the robot-side runtime and the
torch model on the sample frames and compare (:mod:`detservo.export.parity`; a mismatch
fails the export and leaves no file); write the card with the file's sha256.

An existing ``NAME.onnx`` or ``NAME.json`` is refused before any work unless
``overwrite`` is given; without it the files are also published with a rename that
refuses a target another writer created meanwhile (:func:`detservo.atomic.atomic_file`).
The card is written before the model is renamed into place, and removed if that fails,
so a failed write (a full disk) leaves no model without its card.
"""

from __future__ import annotations

import datetime as _dt
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from detservo.errors import DetservoError
from detservo.export.card import (
    CARD_FORMAT,
    LETTERBOX,
    RESIZE,
    card_path,
    onnx_metadata,
    read_card,
    sha256_file,
    validate_robot_fields,
    write_card,
)
from detservo.outputs import check_not_in_place

OPSET = 17
GRAPH_CHOICE = {
    "ssd-raw": (
        "network + anchor decoding in ONNX, score filter / top-k / per-class NMS (OpenCV) on "
        "the robot side; against torchvision's full graph with NMS inside, measured "
        "interleaved at 2 threads on a 640 x 480 frame with 100 boxes kept: 9.6 vs 10.1 "
        "inferences/s (equal within noise, shared CPU at load 5.7); chosen because the score "
        "threshold stays a runtime choice and parity can be checked anchor by anchor"
    ),
    "points-raw": (
        "network + per-point box decoding in ONNX, per-level score floor and top-k, "
        "per-class NMS (OpenCV) and the cap on the robot side, as torchvision's FCOS does "
        "them; against torchvision's full graph with NMS inside, the accurate tier (FCOS, "
        "640 x 480) on 10 renders, the two interleaved, medians: 1.09-1.23 times the "
        "inferences/s end to end at 2 threads in 5 runs, 1.09 at 1 thread, on a shared "
        "CPU at load 2.9-6.7; onnxruntime's profile at 1 thread: 89 vs 109 ms per call, "
        "the difference the full graph's top-k and NMS, the rest its convolutions; chosen "
        "for that speed, and because the score threshold stays a runtime choice and "
        "parity can be checked point by point"
    ),
    "torchvision-full": (
        "torchvision's whole graph with NMS inside: R-CNN's RPN and RoI stages cannot run "
        "outside it in numpy at a reasonable cost"
    ),
}
RAW_GRAPHS = ("ssd-raw", "points-raw")
"""Graph kinds whose postprocessing runs in numpy on the robot side (raw outputs)."""
ROBOT_SCORE_THRESHOLD = 0.25
PARITY_FLOOR = 0.01


def sample_frames(
    source: str | Path | None, n: int = 8, seed: int = 0, size=(640, 480)
) -> list[np.ndarray]:
    """RGB frames for the parity check: images of a folder / canonical dataset, else seeded noise."""
    if source is None:
        rng = np.random.default_rng(seed)
        w, h = size
        return [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(n)]
    return [img for _, img in list_images(source, limit=n)]


def list_images(source: str | Path, limit: int | None = None):
    """(path, RGB image) of the images under ``source`` (a file or folder, sorted, recursive)."""
    from detservo.datasets.imageio import image_files, read_rgb

    source = Path(source)
    if source.is_file():
        paths = [source]
    elif source.is_dir():
        paths = image_files(source)
    else:
        raise DetservoError("image source not found", where=source)
    if not paths:
        raise DetservoError("no images found", where=source)
    for p in paths[:limit]:
        yield p, read_rgb(p)


def graph_kind_of(model) -> str:
    """The graph kind a model exports as: ``ssd-raw`` (SSD), ``points-raw`` (anchor-free,
    :func:`~detservo.export.graph.is_points`), else ``torchvision-full``."""
    from detservo.export.graph import is_points, is_ssd

    if is_ssd(model):
        return "ssd-raw"
    return "points-raw" if is_points(model) else "torchvision-full"


def raw_graph(model, graph_kind: str, width: int, height: int):
    """The eval-mode torch module of a raw graph kind (:data:`RAW_GRAPHS`) at the input
    ``width`` x ``height``."""
    from detservo.export.graph import PointsRawGraph, SSDRawGraph

    graph = SSDRawGraph if graph_kind == "ssd-raw" else PointsRawGraph
    return graph(model, height, width).eval()


def graph_input_size(model, ck: dict[str, Any], frames: list[np.ndarray]) -> tuple[int, int]:
    """(width, height) of the graph input: SSD's fixed square, else what torchvision's
    resize makes of the sample frames (s = min(min_size / min(h, w), max_size / max(h, w)))."""
    from detservo.export.graph import is_ssd

    if is_ssd(model):
        h, w = model.transform.fixed_size[1], model.transform.fixed_size[0]
        return int(w), int(h)
    shapes = {f.shape[:2] for f in frames}
    if len(shapes) != 1:
        raise DetservoError(
            f"sample frames have several sizes {sorted(shapes)}; the fixed-size export needs one"
        )
    h0, w0 = shapes.pop()
    t = model.transform
    s = min(t.min_size[-1] / min(h0, w0), t.max_size / max(h0, w0))
    return int(np.floor(w0 * s)), int(np.floor(h0 * s))


def class_sizes_from(spec_path: str | Path, names: list[str]) -> list[dict[str, Any]]:
    """The classes ``names`` with their physical sizes from the dataset spec ``spec_path``
    (a ``dataset.yaml``), whose classes must be the same names in the same order."""
    from detservo.datasets.spec import DatasetSpec

    spec = DatasetSpec.load(Path(spec_path))
    if spec.names != names:
        raise DetservoError(
            f"classes {spec.names} are not the model's {names} (same names, same order)",
            where=spec_path,
        )
    return [{"name": c.name, "width": c.width, "height": c.height} for c in spec.classes]


def build_card(
    ck,
    checkpoint,
    graph_kind,
    model,
    width,
    height,
    onnx_name,
    sizes: str | Path | None = None,
    box_voting_iou: float | None = None,
    score_threshold: float | None = None,
    level_points: list[int] | None = None,
) -> dict[str, Any]:
    """The handoff card; class sizes from the checkpoint's dataset spec, or from the
    ``dataset.yaml`` ``sizes`` when given (sizes measured after training);
    ``level_points`` (``points-raw``): the graph's points per pyramid level;
    ``box_voting_iou`` (SSD only) turns on box voting in the postprocessing;
    ``score_threshold`` is the robot's default score floor (None: ``ROBOT_SCORE_THRESHOLD``)."""
    from detservo.training.letterbox import is_letterboxed
    from detservo.training.registry import inference_proposals

    spec_classes = ck["spec"]["classes"]
    if sizes is not None:
        spec_classes = class_sizes_from(sizes, [c["name"] for c in spec_classes])
    classes = [
        {"name": c["name"], "width": c.get("width"), "height": c.get("height")}
        for c in spec_classes
    ]
    t = model.transform
    nms = model.nms_thresh if hasattr(model, "nms_thresh") else model.roi_heads.nms_thresh
    recipe = ck.get("recipe") or {}
    return {
        "format": CARD_FORMAT,
        "name": Path(onnx_name).stem,
        "onnx": Path(onnx_name).name,
        "sha256": None,
        "model_name": ck["model_name"],
        "graph": graph_kind,
        "opset": OPSET,
        "input": {
            "width": width,
            "height": height,
            "layout": "NCHW" if graph_kind in RAW_GRAPHS else "CHW",
            "dtype": "float32",
            "colour": "RGB",
            "scale": 1 / 255,
            "resize": LETTERBOX if is_letterboxed(model) else RESIZE,
            "mean": [float(v) for v in t.image_mean],
            "std": [float(v) for v in t.image_std],
            "normalisation_in_graph": True,
        },
        "classes": classes,
        "postprocess": {
            "score_threshold": float(
                ROBOT_SCORE_THRESHOLD if score_threshold is None else score_threshold
            ),
            "nms_iou": float(nms),
            "topk_candidates": int(getattr(model, "topk_candidates", 0)) or None,
            "max_detections": int(recipe.get("max_detections", 100)),
            "rpn_proposals": inference_proposals(model),
            "box_voting_iou": box_voting_iou,
            "level_points": level_points,
            "where": "numpy (detservo.export.runtime)"
            if graph_kind in RAW_GRAPHS
            else "in the graph",
        },
        "eval": None,
        "speed": None,
        "graph_choice": GRAPH_CHOICE[graph_kind],
        "parity": None,
        "provenance": {
            "checkpoint": str(checkpoint),
            "checkpoint_sha256": sha256_file(checkpoint),
            "epoch": ck.get("epoch"),
            "best_map50": ck.get("best_map"),
            "annotations_hash": ck.get("annotations_hash"),
            "dataset": ck["spec"].get("name"),
            "recipe": recipe,
            "exported": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
            **inherited_lineage(ck, checkpoint),
        },
    }


def inherited_lineage(ck: dict[str, Any], checkpoint) -> dict[str, Any]:
    """``{"lineage": [...]}`` when the run trained on from an export whose card has a
    lineage: that lineage and this run as its next step (its weights, recipe, dataset and
    checkpoint); else nothing. Each step of a model trained in several runs stays in the
    card of the last."""
    weights = str((ck.get("recipe") or {}).get("weights") or "")
    if not weights.lower().endswith(".onnx"):
        return {}
    try:
        earlier = read_card(card_path(weights))
    except DetservoError:  # moved or edited since the run: the step is not known
        return {}
    lineage = (earlier.get("provenance") or {}).get("lineage")
    if not isinstance(lineage, list) or not lineage:
        return {}
    step = {
        "step": len(lineage) + 1,
        "weights": weights,
        "weights_sha256": earlier.get("sha256"),
        "recipe": ck.get("recipe"),
        "dataset": ck["spec"].get("name"),
        "checkpoint": str(checkpoint),
        "epoch": ck.get("epoch"),
    }
    return {"lineage": [*lineage, step]}


def trace_to_onnx(model, graph_kind: str, width: int, height: int, path: Path) -> None:
    import torch

    from detservo.export.graph import FullGraph

    if graph_kind in RAW_GRAPHS:
        module = raw_graph(model, graph_kind, width, height)
        example = torch.rand(1, 3, height, width, generator=torch.Generator().manual_seed(0))
        outputs = ["boxes", "scores"]
    else:
        module = FullGraph(model).eval()
        example = torch.rand(3, height, width, generator=torch.Generator().manual_seed(0))
        outputs = ["boxes", "labels", "scores"]
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            module,
            (example,),
            str(path),
            dynamo=False,
            opset_version=OPSET,
            input_names=["images"],
            output_names=outputs,
        )
        if graph_kind == "points-raw":
            fix_output_shapes(path, [tuple(t.shape) for t in module(example)])


def fix_output_shapes(path: Path, shapes: list[tuple[int, ...]]) -> None:
    """Write the fixed ``shapes`` of a fixed-size graph's outputs into the ONNX file at
    ``path`` (where the tracer's shape inference left them unnamed-symbolic), so that the
    layout check holds the point count to the card's."""
    import onnx

    m = onnx.load(str(path))
    for output, shape in zip(m.graph.output, shapes, strict=True):
        dims = output.type.tensor_type.shape.dim
        if len(dims) != len(shape):
            raise DetservoError(f"output {output.name} has rank {len(dims)}, not {len(shape)}")
        for dim, size in zip(dims, shape, strict=True):
            dim.ClearField("dim_param")
            dim.dim_value = int(size)
    onnx.save(m, str(path))


def add_metadata(path: Path, metadata: dict[str, str]) -> None:
    import onnx

    m = onnx.load(str(path))
    del m.metadata_props[:]
    for k, v in metadata.items():
        entry = m.metadata_props.add()
        entry.key, entry.value = k, v
    m.producer_name = "detservo"
    onnx.save(m, str(path))


def check_parity(model, onnx_path: Path, card: dict, frames: list[np.ndarray]):
    """:func:`parity_with` the ONNX file ``onnx_path`` under ``card``."""
    from detservo.export.runtime import OnnxModel

    return parity_with(model, OnnxModel(onnx_path, card=card), frames)


def parity_with(model, runtime, frames: list[np.ndarray]):
    """Torch ``model`` against the loaded ONNX model ``runtime`` on ``frames``: the raw graph
    outputs (``ssd-raw``, ``points-raw``: every anchor's or point's box and scores) and the
    detections, matched one to one; raises ParityError on any
    real difference. Sets the score floor ``PARITY_FLOOR`` (and the card's detection cap)
    on both, and turns the runtime's box voting off (torch has none: compared before it).
    Against a ``points-raw`` graph, an FCOS model's detections are its own without the
    background column (:func:`~detservo.export.graph.without_background`), as the graph's."""
    from detservo.export.graph import without_background
    from detservo.export.parity import ParityResult, compare_detections, compare_raw
    from detservo.export.torch_model import torch_detect
    from detservo.training.registry import set_inference_limits

    cap = runtime.max_detections
    set_inference_limits(model, PARITY_FLOOR, cap)
    runtime.score_threshold = PARITY_FLOOR
    runtime.box_voting_iou = None
    n = 0
    box = score = 0.0
    raw = None
    if runtime.graph in RAW_GRAPHS:
        import torch

        raw = raw_graph(model, runtime.graph, runtime.width, runtime.height)
    for k, frame in enumerate(frames):
        where = f"sample frame {k}"
        if raw is not None:
            x = runtime.preprocess(frame, "RGB")
            with torch.inference_mode():
                ref = [t.numpy() for t in raw(torch.from_numpy(x))]
            bd, sd = compare_raw(ref, runtime.run_graph(x), where)
            box, score = max(box, bd), max(score, sd)
        with without_background(model, runtime.graph):
            a = torch_detect(model, frame)
        b = runtime(frame)
        m, bd, sd = compare_detections(a, b, PARITY_FLOOR, cap, where=where)
        n, box, score = n + m, max(box, bd), max(score, sd)
    return ParityResult(len(frames), n, box, score)


def check_outputs(out: str | Path, overwrite: bool, int8: bool = False) -> list[Path]:
    """The files an export to ``out`` writes (NAME.onnx, NAME.json and, with ``int8``,
    NAME-int8.onnx and its card); refuses a non-.onnx ``out``, and without ``overwrite``
    any of them that exists."""
    out = Path(out)
    if out.suffix != ".onnx":
        raise DetservoError("the output must be a .onnx path", where=out)
    paths = [out, card_path(out)]
    if int8:
        from detservo.export.quantize import int8_path

        paths += [int8_path(out), card_path(int8_path(out))]
    if not overwrite:
        for p in paths:
            if os.path.lexists(p):
                raise DetservoError("output exists (pass --overwrite to replace it)", where=p)
    return paths


def export_checkpoint(
    checkpoint: str | Path,
    out: str | Path,
    samples: str | Path | None = None,
    overwrite: bool = False,
    proposals: int | None = None,
    sizes: str | Path | None = None,
    box_voting_iou: float | None = None,
    score_threshold: float | None = None,
) -> dict[str, Any]:
    """Export ``checkpoint`` to ``out`` (NAME.onnx) and its card NAME.json; returns the card.
    ``score_threshold``: the card's default score floor on the robot (``postprocess``; None:
    ``ROBOT_SCORE_THRESHOLD``), a model's own operating point, e.g. its best-F1 score on
    the val split (FCOS's sigmoid scores sit higher than SSD's softmax ones).
    ``box_voting_iou`` (SSD only): the card's postprocessing averages each kept box with
    the candidates that overlap it by this IoU (:func:`~detservo.export.runtime.box_voting`);
    the parity check compares torch with the ONNX model before voting.
    ``sizes``: a ``dataset.yaml`` whose class sizes the card takes instead of the checkpoint's.
    Without ``overwrite`` an existing NAME.onnx or NAME.json is refused before any work.
    ``proposals`` (R-CNN only): the RPN proposals per image the graph keeps, in place of the
    checkpoint recipe's (:func:`~detservo.training.registry.set_inference_limits`)."""
    from detservo.atomic import atomic_file
    from detservo.export.torch_model import load_torch_model

    out = Path(out)
    for path in check_outputs(out, overwrite):
        check_not_in_place(path, [checkpoint, samples, sizes])
    if box_voting_iou is not None and not 0 < box_voting_iou <= 1:
        raise DetservoError(f"box voting IoU must be in (0, 1], got {box_voting_iou}")
    if score_threshold is not None and not 0 < score_threshold < 1:
        raise DetservoError(f"the score threshold must be in (0, 1), got {score_threshold}")
    model, ck = load_torch_model(checkpoint, proposals=proposals)
    frames = sample_frames(samples)
    graph_kind = graph_kind_of(model)
    if box_voting_iou is not None and graph_kind != "ssd-raw":
        raise DetservoError("box voting applies to SSD models only", where=checkpoint)
    if graph_kind != "ssd-raw" and samples is None:
        frames = sample_frames(None, size=(model.transform.max_size, model.transform.min_size[-1]))
    width, height = graph_input_size(model, ck, frames)
    level_points = None
    if graph_kind == "points-raw":
        level_points = raw_graph(model, graph_kind, width, height).level_points
    card = build_card(
        ck,
        checkpoint,
        graph_kind,
        model,
        width,
        height,
        out.name,
        sizes,
        box_voting_iou,
        score_threshold,
        level_points,
    )
    validate_robot_fields(card, where=checkpoint)
    card_file = card_path(out)
    card_written = False
    try:
        with atomic_file(out, overwrite=overwrite) as tmp_onnx:
            trace_to_onnx(model, graph_kind, width, height, tmp_onnx)
            add_metadata(tmp_onnx, onnx_metadata(card))
            card["sha256"] = sha256_file(tmp_onnx)
            parity = check_parity(model, tmp_onnx, card, frames)
            card["parity"] = {
                **parity.to_json(),
                "samples": str(samples) if samples else "seeded noise frames",
            }
            # the card first, the model when it is in place: a failed write of either
            # (a full disk) leaves no model without its card
            write_card(card_file, card, overwrite=overwrite)
            card_written = True
    except BaseException:
        if card_written and not overwrite:
            card_file.unlink(missing_ok=True)
        raise
    return card
