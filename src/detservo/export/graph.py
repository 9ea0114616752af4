"""What goes into the ONNX graph: torch modules wrapping a trained torchvision detector.

``ssd-raw`` (SSD / SSDlite): the network and its box decoding, no resize, no NMS.
Input ``images``: (1, 3, H, W) float32 RGB in [0, 1] at the fixed input size.
In the graph: x_n = (x - mean) / std, backbone, heads, then for every anchor
a = (a_x0, a_y0, a_x1, a_y1) with centre (a_cx, a_cy) and size (a_w, a_h) and
regression (d_x, d_y, d_w, d_h) (box-coder weights w = (10, 10, 5, 5)):

    c_x = a_cx + d_x / w_x * a_w        c_y = a_cy + d_y / w_y * a_h
    b_w = a_w * exp(min(d_w / w_w, log(1000 / 16)))   (b_h likewise)

the box (c_x - b_w/2, c_y - b_h/2, c_x + b_w/2, c_y + b_h/2) clipped to the input
(pixels of the H x W input), and the class probabilities softmax(logits) without the
background column. Outputs ``boxes`` (A, 4) and ``scores`` (A, C). Score filtering,
per-class top-k and per-class NMS run in numpy on the robot side
(:func:`detservo.export.runtime.ssd_postprocess`), exactly as torchvision's
``SSD.postprocess_detections`` does.

``points-raw`` (anchor-free: torchvision's FCOS, or any detector with a
``points_outputs`` method): the network and its per-point box decoding, no resize, no
NMS. Input ``images``: (1, 3, H, W) float32 RGB in [0, 1] at the fixed input size. In
the graph: x_n = (x - mean) / std, zero-padded at the right and bottom to
H_p x W_p, the multiples of the model's ``size_divisible`` (what torchvision's batching
does), then the network's per-point outputs (:class:`FCOSPoints` for FCOS):
for the point of level l at cell (i, j), its reference box
a = (j s_l - s_l/2, i s_l - s_l/2, j s_l + s_l/2, i s_l + s_l/2) (torchvision's anchor
generator on the padded input, s_l = H_p / rows of level l), centre (a_cx, a_cy), side
s_l, and the head's regression (d_l, d_t, d_r, d_b) >= 0 (torchvision's
``BoxLinearCoder`` with ``normalize_by_size``):

    box = (a_cx - d_l s_l, a_cy - d_t s_l, a_cx + d_r s_l, a_cy + d_b s_l)

clipped to the unpadded input, x in [0, W], y in [0, H]; the score of class c is
sqrt(sigmoid(z_c) sigmoid(z_ctr)), class logit z_c and centre-ness logit z_ctr: what
``FCOS.postprocess_detections`` ranks. Without the background column: torchvision's
FCOS has a logit for label 0 too, which training holds at target 0 everywhere (no box
has label 0); torch's detections of label 0 would be class -1, none of the card's
classes, and the graph leaves that column out (the export's parity check holds the graph
to the torch model without it, :func:`without_background`). Outputs ``boxes`` (P, 4) and ``scores`` (P, C), the
points level by level (the card's ``postprocess.level_points``), within a level
row-major. Per level the score floor and the top-k (point, class) pairs, then per-class
NMS over all levels and the cap run in numpy
(:func:`detservo.export.runtime.points_postprocess`), exactly as torchvision's
``FCOS.postprocess_detections`` does.

``torchvision-full`` (the other torchvision detectors: the R-CNNs): torchvision's whole inference graph
(normalise, resize, network, decoding, NMS) traced for one fixed input size. Input
``images`` (3, H, W) float32 RGB in [0, 1]; outputs ``boxes`` (D, 4) xyxy in input
pixels, ``labels`` (D,) int64 with background 0, ``scores`` (D,).

These inputs and outputs are what the runtime holds a loaded graph to
(:data:`detservo.export.layout.GRAPH_LAYOUTS`): a change here is a change there.
"""

from __future__ import annotations

import contextlib
import math

import torch
from torchvision.models.detection.image_list import ImageList
from torchvision.ops import clip_boxes_to_image

from detservo.errors import DetservoError


class _RawGraph(torch.nn.Module):
    """What both raw graphs share: the detector, its fixed height x width input and its
    normalisation x_n = (x - mean) / std as buffers."""

    def __init__(self, model: torch.nn.Module, height: int, width: int):
        super().__init__()
        self.model = model
        mean = torch.tensor(model.transform.image_mean, dtype=torch.float32).view(1, 3, 1, 1)
        std = torch.tensor(model.transform.image_std, dtype=torch.float32).view(1, 3, 1, 1)
        self.register_buffer("mean", mean)
        self.register_buffer("std", std)
        self.height, self.width = height, width

    def normalise(self, images: torch.Tensor) -> torch.Tensor:
        return (images - self.mean) / self.std


class SSDRawGraph(_RawGraph):
    """SSD / SSDlite without the torchvision transform and NMS (see module docstring)."""

    def __init__(self, model: torch.nn.Module, height: int, width: int):
        super().__init__(model, height, width)
        with torch.no_grad():  # anchors depend only on the fixed input size
            dummy = torch.zeros(1, 3, height, width)
            feats = list(model.backbone(dummy).values())
            anchors = model.anchor_generator(ImageList(dummy, [(height, width)]), feats)[0]
        self.register_buffer("anchors", anchors)

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = self.normalise(images)
        feats = list(self.model.backbone(x).values())
        head = self.model.head(feats)
        boxes = self.model.box_coder.decode_single(head["bbox_regression"][0], self.anchors)
        boxes = clip_boxes_to_image(boxes, (self.height, self.width))
        scores = torch.softmax(head["cls_logits"][0], dim=-1)[:, 1:]
        return boxes, scores


class FCOSPoints:
    """torchvision FCOS's per-point outputs on a normalised, padded input of one fixed size:
    the ``points_outputs`` of an FCOS model (the module docstring's maths).

    ``__call__(x)``, x (1, 3, H_p, W_p) -> (boxes (P, 4) unclipped, padded-input pixels,
    scores (P, C) of the C classes without background, points per level). The points depend only on the input size: computed
    once, by torchvision's own anchor generator."""

    def __init__(self, model: torch.nn.Module, padded_height: int, padded_width: int):
        self.model = model
        with torch.no_grad():
            dummy = torch.zeros(1, 3, padded_height, padded_width)
            feats = list(model.backbone(dummy).values())
            images = ImageList(dummy, [(padded_height, padded_width)])
            self.points = model.anchor_generator(images, feats)[0]
        self.level_sizes = [int(f.shape[-2] * f.shape[-1]) for f in feats]

    def __call__(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, list[int]]:
        head = self.model.head(list(self.model.backbone(x).values()))
        boxes = self.model.box_coder.decode(head["bbox_regression"][0], self.points)
        scores = torch.sqrt(
            torch.sigmoid(head["cls_logits"][0][:, 1:]) * torch.sigmoid(head["bbox_ctrness"][0])
        )
        return boxes, scores, self.level_sizes


@contextlib.contextmanager
def without_background(model: torch.nn.Module, graph_kind: str = "points-raw"):
    """Within the block, a torchvision FCOS ``model`` scores torchvision's label 0
    (background) nowhere: its class logit is -inf, so its score sqrt(sigmoid(z_0) ...)
    is 0 and never passes a floor, and the per-level top-k ranks the C classes only, as
    the ``points-raw`` graph's outputs do (the module docstring). Other models and
    other graph kinds are left as they are."""
    from torchvision.models.detection.fcos import FCOS

    if graph_kind != "points-raw" or not isinstance(model, FCOS):
        yield model
        return

    def drop_background(_module, _inputs, outputs):
        logits = outputs["cls_logits"].clone()
        logits[..., 0] = float("-inf")
        return {**outputs, "cls_logits": logits}

    handle = model.head.register_forward_hook(drop_background)
    try:
        yield model
    finally:
        handle.remove()


def padded_size(model: torch.nn.Module, height: int, width: int) -> tuple[int, int]:
    """(H_p, W_p): ``height`` and ``width`` rounded up to the model's ``size_divisible``."""
    d = int(model.transform.size_divisible)
    return math.ceil(height / d) * d, math.ceil(width / d) * d


class PointsRawGraph(_RawGraph):
    """An anchor-free detector without the torchvision transform and NMS (module docstring).

    The per-point outputs come from ``model.points_outputs(x)`` where the model has that
    method, else from :class:`FCOSPoints`: either takes x, the normalised and padded
    (1, 3, H_p, W_p) input, and returns (boxes (P, 4) xyxy unclipped in padded-input
    pixels, scores (P, C) of the C classes without background (torch label c + 1 is
    class c), the points per level). ``level_points``: the points
    per level, in output order."""

    def __init__(self, model: torch.nn.Module, height: int, width: int):
        super().__init__(model, height, width)
        padded_h, padded_w = padded_size(model, height, width)
        self.pad = (0, padded_w - width, 0, padded_h - height)  # left, right, top, bottom
        if callable(getattr(model, "points_outputs", None)):
            self.points_outputs = model.points_outputs
        else:
            self.points_outputs = FCOSPoints(model, padded_h, padded_w)
        with torch.no_grad():
            boxes, _, sizes = self.points_outputs(torch.zeros(1, 3, padded_h, padded_w))
        self.level_points = [int(n) for n in sizes]
        if sum(self.level_points) != boxes.shape[0]:
            raise DetservoError(
                f"points_outputs gave {boxes.shape[0]} points, its levels {self.level_points}"
            )

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = torch.nn.functional.pad(self.normalise(images), self.pad)
        boxes, scores, _ = self.points_outputs(x)
        boxes = clip_boxes_to_image(boxes, (self.height, self.width))
        return boxes, scores


class FullGraph(torch.nn.Module):
    """torchvision's inference path for one (3, H, W) image; labels keep background 0."""

    def __init__(self, model: torch.nn.Module):
        super().__init__()
        self.model = model

    def forward(self, image: torch.Tensor):
        out = self.model([image])[0]
        return out["boxes"], out["labels"], out["scores"]


def is_ssd(model: torch.nn.Module) -> bool:
    from torchvision.models.detection.ssd import SSD

    return isinstance(model, SSD)


def is_points(model: torch.nn.Module) -> bool:
    """An anchor-free detector the ``points-raw`` graph takes: torchvision's FCOS, or a
    model with a ``points_outputs`` method (:class:`PointsRawGraph`)."""
    from torchvision.models.detection.fcos import FCOS

    return isinstance(model, FCOS) or callable(getattr(model, "points_outputs", None))
