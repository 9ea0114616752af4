"""Box formats. Inside detservo boxes are pixel ``xyxy`` (x0, y0, x1, y1), float64,
with x to the right and y down, pixel edges at integers (a box covering pixel
columns 10..19 is x0 = 10, x1 = 20). Other formats exist only at file boundaries:

- COCO ``xywh``: (x0, y0, w, h) in pixels;
- darknet / YOLO ``cxcywh`` normalised: (cx / W, cy / H, w / W, h / H).
"""

from __future__ import annotations

import numpy as np


def as_boxes(boxes) -> np.ndarray:
    """Any sequence of 4-vectors as an (N, 4) float64 array (N may be 0)."""
    return np.asarray(boxes, dtype=np.float64).reshape(-1, 4)


def xywh_to_xyxy(boxes) -> np.ndarray:
    b = as_boxes(boxes).copy()
    b[:, 2:] += b[:, :2]
    return b


def xyxy_to_xywh(boxes) -> np.ndarray:
    b = as_boxes(boxes).copy()
    b[:, 2:] -= b[:, :2]
    return b


def cxcywhn_to_xyxy(boxes, width: int, height: int) -> np.ndarray:
    """Normalised centre-size boxes to pixel xyxy: x0 = (cx - w/2) W, ..."""
    b = as_boxes(boxes)
    scale = np.array([width, height, width, height], dtype=np.float64)
    c, s = b[:, :2], b[:, 2:]
    return np.concatenate([c - s / 2, c + s / 2], axis=1) * scale


def xyxy_to_cxcywhn(boxes, width: int, height: int) -> np.ndarray:
    """Pixel xyxy boxes to normalised centre-size: cx = (x0 + x1) / 2W, w = (x1 - x0) / W, ..."""
    b = as_boxes(boxes)
    scale = np.array([width, height, width, height], dtype=np.float64)
    return np.concatenate([(b[:, :2] + b[:, 2:]) / 2, b[:, 2:] - b[:, :2]], axis=1) / scale


def area(boxes) -> np.ndarray:
    b = as_boxes(boxes)
    return np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)


def iou_matrix(a, b) -> np.ndarray:
    """Pairwise IoU of (N, 4) and (M, 4) xyxy boxes: |A n B| / |A u B|, shape (N, M)."""
    a, b = as_boxes(a), as_boxes(b)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    wh = np.clip(rb - lt, 0, None)
    inter = wh[..., 0] * wh[..., 1]
    union = area(a)[:, None] + area(b)[None, :] - inter
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(union > 0, inter / union, 0.0)
