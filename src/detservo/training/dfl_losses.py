"""Box edges as distributions, and the losses of a quality-scored, anchor-free head.

**Edges as distributions** (Li et al., Generalized Focal Loss, 2020). At a point p of a
level with stride s the head predicts, for each edge e in (left, top, right, bottom),
logits z_e,0 ... z_e,R over the distances 0, 1, ..., R (in strides). The distance is the
expectation

    d_e = s * sum_k softmax(z_e)_k * k          (pixels, 0 <= d_e <= R s)

and the box is (p_x - d_l, p_y - d_t, p_x + d_r, p_y + d_b).

**Distribution focal loss**: for a target distance y (in strides, clipped to
[0, R - 0.01]) between the bins k = floor(y) and k + 1,

    DFL = -((k + 1 - y) log softmax(z)_k + (y - k) log softmax(z)_(k+1))

whose minimum puts all mass on the two bins around y, with expectation exactly y.

**Quality focal loss** (same paper): the class score is trained toward a soft target
q in [0, 1] (for the assigned class of a positive point its localisation quality, else
0), with sigma = sigmoid(x):

    QFL = BCE(sigma, q) * |q - sigma|^beta          (beta = 2)

so the class score ranks boxes by how well they are placed, as the NMS needs.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def expected_distances(logits: torch.Tensor, reg_max: int) -> torch.Tensor:
    """(..., 4 (R + 1)) edge logits -> (..., 4) expected distances in strides."""
    bins = torch.arange(reg_max + 1, dtype=logits.dtype, device=logits.device)
    probs = logits.unflatten(-1, (4, reg_max + 1)).softmax(-1)
    return (probs * bins).sum(-1)


def distances_to_boxes(points: torch.Tensor, distances: torch.Tensor) -> torch.Tensor:
    """Points (..., 2) and distances (..., 4) = (l, t, r, b), same units -> boxes (x0, y0, x1, y1)."""
    x, y = points[..., 0], points[..., 1]
    left, top, right, bottom = distances.unbind(-1)
    return torch.stack([x - left, y - top, x + right, y + bottom], dim=-1)


def boxes_to_distances(points: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Points (..., 2) and boxes (..., 4) -> distances (l, t, r, b) from each point to the edges."""
    x, y = points[..., 0], points[..., 1]
    return torch.stack(
        [x - boxes[..., 0], y - boxes[..., 1], boxes[..., 2] - x, boxes[..., 3] - y], dim=-1
    )


def distribution_focal_loss(logits: torch.Tensor, target: torch.Tensor, reg_max: int):
    """DFL per edge: ``logits`` (N, 4 (R + 1)), ``target`` (N, 4) in strides -> (N, 4)."""
    y = target.clamp(0, reg_max - 0.01)
    left = y.floor().long()
    w_right = y - left
    log_p = logits.unflatten(-1, (4, reg_max + 1)).log_softmax(-1)
    at_left = log_p.gather(-1, left.unsqueeze(-1)).squeeze(-1)
    at_right = log_p.gather(-1, (left + 1).unsqueeze(-1)).squeeze(-1)
    return -((1 - w_right) * at_left + w_right * at_right)


def quality_focal_loss(logits: torch.Tensor, quality: torch.Tensor, beta: float = 2.0):
    """QFL per element: class ``logits`` and soft targets ``quality`` of one shape."""
    sigma = logits.sigmoid()
    bce = F.binary_cross_entropy_with_logits(logits, quality, reduction="none")
    return bce * (quality - sigma).abs().pow(beta)
