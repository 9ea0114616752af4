"""Confusion matrix of detections against ground truth, at one score and IoU threshold.

Rows: ground-truth class (last row "background": detections matching no ground truth);
columns: predicted class (last column "missed": ground truths no detection matched).
Per image, the detections with score > ``score`` are taken in descending score
order; each claims the unclaimed ground truth (any class) of highest IoU if that IoU
> ``iou``; a claim counts at [gt class, predicted class].
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Sequence

import numpy as np

from detservo.datasets.boxes import iou_matrix, xywh_to_xyxy
from detservo.datasets.canonical import Split


def confusion_matrix(
    split: Split, predictions: Sequence[dict], n_classes: int, score: float = 0.25, iou: float = 0.5
) -> np.ndarray:
    """(n_classes + 1) x (n_classes + 1) integer counts (see module docstring)."""
    m = np.zeros((n_classes + 1, n_classes + 1), dtype=np.int64)
    by_image = defaultdict(list)
    for p in predictions:
        if p["score"] > score:
            by_image[p["image_id"]].append(p)
    for rec in split.images:
        anns = [a for a in split.annotations_of(rec["id"]) if not a.get("iscrowd", 0)]
        gt_boxes = xywh_to_xyxy([a["bbox"] for a in anns]) if anns else np.zeros((0, 4))
        gt_cls = np.array([a["category_id"] for a in anns], dtype=np.int64)
        dets = sorted(by_image.get(rec["id"], []), key=lambda p: -p["score"])
        claimed = np.zeros(len(anns), bool)
        if dets and anns:
            ious = iou_matrix(xywh_to_xyxy([d["bbox"] for d in dets]), gt_boxes)
        for k, d in enumerate(dets):
            if anns:
                row = np.where(claimed, -1.0, ious[k])
                g = int(np.argmax(row))
                if row[g] > iou:
                    claimed[g] = True
                    m[gt_cls[g], d["category_id"]] += 1
                    continue
            m[n_classes, d["category_id"]] += 1
        for g in np.flatnonzero(~claimed):
            m[gt_cls[g], n_classes] += 1
    return m
