"""An IoU box loss for SSD, beside torchvision's smooth L1 on the encoded offsets.

SSD regresses, per default box a = (x_a, y_a, w_a, h_a), the offsets
t = (10 (x - x_a) / w_a, 10 (y - y_a) / h_a, 5 log(w / w_a), 5 log(h / h_a)) and
torchvision's loss is smooth L1 on t, summed over the matched default boxes and
divided by their count N. An error of one pixel costs the same on a 10 px box as on a
100 px one relative to the anchor, yet it costs the small box ten times more IoU. The
loss added here works on the decoded box b = decode(t, a) in input pixels:

    L_iou = (1 / N) sum_matched (1 - IoU(b, g) + R(b, g))

with R = 0 for plain IoU and, after torchvision.ops: GIoU, R = |C - (b u g)| / |C| (C
the smallest box enclosing both); DIoU, R = rho^2 / c^2 (centre distance over the
enclosing box's diagonal); CIoU, DIoU plus alpha v, v = (4 / pi^2)(atan(w_g / h_g) -
atan(w / h))^2 (the aspect-ratio term). It is scale-free: the same relative error costs
the same on every box size, which is where the squashed 320 input loses mAP@0.75.
"""

from __future__ import annotations

import torch
from torchvision.models.detection.ssd import SSD
from torchvision.ops import complete_box_iou_loss, distance_box_iou_loss, generalized_box_iou_loss

from detservo.errors import DetservoError

IOU_LOSSES = {
    "giou": generalized_box_iou_loss,
    "diou": distance_box_iou_loss,
    "ciou": complete_box_iou_loss,
}
"""The IoU losses a recipe may name (``iou_loss``), from torchvision.ops."""


class SSDWithIoULoss(SSD):
    """torchvision's SSD whose training loss has a third term, ``box_iou``: the IoU loss
    named by ``self.iou_loss`` over the same matched default boxes as smooth L1."""

    iou_loss: str = "giou"

    def compute_loss(self, targets, head_outputs, anchors, matched_idxs):
        losses = super().compute_loss(targets, head_outputs, anchors, matched_idxs)
        loss_fn = IOU_LOSSES[self.iou_loss]
        total, matched = head_outputs["bbox_regression"].new_zeros((), dtype=torch.float32), 0
        for target, regression, anchors_i, matched_i in zip(
            targets, head_outputs["bbox_regression"], anchors, matched_idxs, strict=True
        ):
            foreground = torch.where(matched_i >= 0)[0]
            if foreground.numel() == 0:
                continue
            matched += foreground.numel()
            boxes = self.box_coder.decode_single(
                regression[foreground].float(), anchors_i[foreground].float()
            )
            total = total + loss_fn(boxes, target["boxes"][matched_i[foreground]].float(), "sum")
        losses["box_iou"] = total / max(1, matched)
        return losses


def with_iou_loss(model: torch.nn.Module, kind: str) -> torch.nn.Module:
    """Give an SSD ``model`` the IoU box loss ``kind`` (giou | diou | ciou), in place.

    The model's class becomes :class:`SSDWithIoULoss`, which differs from SSD only in
    ``compute_loss``: the weights, the inference path and the export are unchanged."""
    if kind not in IOU_LOSSES:
        raise DetservoError(f"unknown iou_loss '{kind}' (one of none, {', '.join(IOU_LOSSES)})")
    if not isinstance(model, SSD):
        raise DetservoError(f"iou_loss applies to SSD models only, not {type(model).__name__}")
    model.__class__ = SSDWithIoULoss
    model.iou_loss = kind
    return model
