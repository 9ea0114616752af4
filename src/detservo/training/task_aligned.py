"""Task-aligned assignment of points to ground-truth boxes (Feng et al., TOOD, 2021).

For a box g of class c and a point p, with the head's current class score s_p,c and
the IoU u_p,g of the point's predicted box with g (both held constant, no gradient),
the alignment is

    t_p,g = s_p,c^alpha * u_p,g^beta                 (alpha = 1, beta = 6)

Candidates of g: the points whose centre lies inside g and whose level can represent
g from there (every point-to-edge distance at most R strides, R the distributions' last
bin). The ``topk`` candidates of largest t are g's positives. A box with no candidate
(smaller than a stride-8 cell between point centres) takes the finest-level point
nearest its centre, so every box trains some point. A point positive for several boxes
keeps the one its predicted box overlaps most.

Targets of a positive point p of box g: the box g, its class c, and the soft class
target (the quality the score should learn)

    q_p = t_p,g / max_p' t_p',g * max_p' u_p',g       (p' over g's positives)

so the best-aligned point of each box is asked for the best IoU any of its points
reached, the others in proportion.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torchvision.ops import box_iou

ALPHA = 1.0
BETA = 6.0
TOPK = 10


@dataclass
class Assignment:
    """Per point: ``positive`` (P,) bool; for positives ``box`` (P, 4), ``label`` (P,)
    0-based class, ``quality`` (P,) soft class target (zero elsewhere)."""

    positive: torch.Tensor
    box: torch.Tensor
    label: torch.Tensor
    quality: torch.Tensor


def candidates(
    points: torch.Tensor, strides: torch.Tensor, boxes: torch.Tensor, reg_max: int
) -> torch.Tensor:
    """(G, P) bool: point p (centre ``points[p]``, stride ``strides[p]``) may train box g."""
    x, y = points[:, 0][None], points[:, 1][None]
    x0, y0, x1, y1 = (boxes[:, k : k + 1] for k in range(4))
    inside = (x > x0) & (x < x1) & (y > y0) & (y < y1)
    reach = torch.maximum(torch.maximum(x - x0, x1 - x), torch.maximum(y - y0, y1 - y))
    representable = reach <= reg_max * strides[None]
    found = inside & representable
    lost = ~found.any(1)
    if lost.any():
        finest = strides == strides.min()
        centre = (boxes[lost, :2] + boxes[lost, 2:]) / 2
        gap = (points[None, :, :] - centre[:, None, :]).abs().amax(-1)
        gap[:, ~finest] = torch.inf
        nearest = gap.argmin(1)
        rows = torch.nonzero(lost).flatten()
        found[rows, nearest] = True
    return found


@torch.no_grad()
def assign(
    points: torch.Tensor,
    strides: torch.Tensor,
    scores: torch.Tensor,
    pred_boxes: torch.Tensor,
    gt_boxes: torch.Tensor,
    gt_labels: torch.Tensor,
    reg_max: int,
    topk: int = TOPK,
) -> Assignment:
    """Assign one image's points (module docstring).

    ``points`` (P, 2) centres and ``strides`` (P,) in input pixels; ``scores`` (P, C)
    class probabilities and ``pred_boxes`` (P, 4) decoded boxes; ``gt_boxes`` (G, 4),
    ``gt_labels`` (G,) 0-based."""
    n_points = points.shape[0]
    positive = torch.zeros(n_points, dtype=torch.bool, device=points.device)
    box = torch.zeros(n_points, 4, dtype=pred_boxes.dtype, device=points.device)
    label = torch.zeros(n_points, dtype=torch.long, device=points.device)
    quality = torch.zeros(n_points, dtype=scores.dtype, device=points.device)
    if gt_boxes.numel() == 0:
        return Assignment(positive, box, label, quality)
    allowed = candidates(points, strides, gt_boxes, reg_max)
    iou = box_iou(gt_boxes, pred_boxes).clamp(min=0)  # (G, P)
    align = scores[:, gt_labels].T.pow(ALPHA) * iou.pow(BETA)
    # a tie-break below any real alignment keeps top-k inside the candidates early on
    ranked = torch.where(allowed, align + 1e-9, torch.full_like(align, -1.0))
    k = min(topk, n_points)
    top = ranked.topk(k, dim=1).indices
    chosen = torch.zeros_like(allowed)
    chosen.scatter_(1, top, True)
    chosen &= allowed
    several = chosen.sum(0) > 1
    if several.any():
        best = torch.where(chosen, iou, torch.full_like(iou, -1.0)).argmax(0)
        one = torch.zeros_like(chosen)
        one[best, torch.arange(n_points, device=points.device)] = True
        chosen = torch.where(several[None], one & chosen, chosen)
    gt_of = chosen.float().argmax(0)
    positive = chosen.any(0)
    align = align * chosen
    iou_pos = iou * chosen
    norm = align.amax(1, keepdim=True).clamp(min=1e-12)
    q = (align / norm * iou_pos.amax(1, keepdim=True)).amax(0)
    box[positive] = gt_boxes[gt_of[positive]]
    label[positive] = gt_labels[gt_of[positive]]
    quality[positive] = q[positive].to(quality.dtype)
    return Assignment(positive, box, label, quality)
