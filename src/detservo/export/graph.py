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

``torchvision-full`` (any torchvision detector): torchvision's whole inference graph
(normalise, resize, network, decoding, NMS) traced for one fixed input size. Input
``images`` (3, H, W) float32 RGB in [0, 1]; outputs ``boxes`` (D, 4) xyxy in input
pixels, ``labels`` (D,) int64 with background 0, ``scores`` (D,).

These inputs and outputs are what the runtime holds a loaded graph to
(:data:`detservo.export.layout.GRAPH_LAYOUTS`): a change here is a change there.
"""

from __future__ import annotations

import torch
from torchvision.models.detection.image_list import ImageList


class SSDRawGraph(torch.nn.Module):
    """SSD / SSDlite without the torchvision transform and NMS (see module docstring)."""

    def __init__(self, model: torch.nn.Module, height: int, width: int):
        super().__init__()
        self.model = model
        mean = torch.tensor(model.transform.image_mean, dtype=torch.float32).view(1, 3, 1, 1)
        std = torch.tensor(model.transform.image_std, dtype=torch.float32).view(1, 3, 1, 1)
        self.register_buffer("mean", mean)
        self.register_buffer("std", std)
        self.height, self.width = height, width
        with torch.no_grad():  # anchors depend only on the fixed input size
            dummy = torch.zeros(1, 3, height, width)
            feats = list(model.backbone(dummy).values())
            anchors = model.anchor_generator(ImageList(dummy, [(height, width)]), feats)[0]
        self.register_buffer("anchors", anchors)

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = (images - self.mean) / self.std
        feats = list(self.model.backbone(x).values())
        head = self.model.head(feats)
        boxes = self.model.box_coder.decode_single(head["bbox_regression"][0], self.anchors)
        boxes = torch.stack(
            [
                boxes[:, 0].clamp(0, self.width),
                boxes[:, 1].clamp(0, self.height),
                boxes[:, 2].clamp(0, self.width),
                boxes[:, 3].clamp(0, self.height),
            ],
            dim=1,
        )
        scores = torch.softmax(head["cls_logits"][0], dim=-1)[:, 1:]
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
