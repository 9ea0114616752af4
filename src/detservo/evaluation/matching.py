"""Matching detections to ground truth, one class at a time, under a named convention.

All AP conventions differ in a few switches, which :class:`MatchRule` names:

- ``strict``: a match needs IoU > t (darknet) or IoU >= t (COCO, Ultralytics);
- ``fallback``: when the best-IoU ground truth is already taken, try the next best
  unmatched one (COCO: yes) or count a false positive (darknet: no);
- ``score_floor``: detections at or below it are dropped first (darknet 0.005);
- ``max_per_image``: keep only the top-k detections per image (COCO 100).

Detections of one class are sorted by score over the whole set (stable, so ties
keep file order) and matched greedily in that order; each ground truth is claimed
at most once. The result, per detection: TP or FP and the IoU of its match.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from detservo.datasets.boxes import iou_matrix


@dataclass(frozen=True)
class MatchRule:
    strict: bool
    fallback: bool
    score_floor: float = 0.0
    max_per_image: int | None = None


DARKNET = MatchRule(strict=True, fallback=False, score_floor=0.005)
COCO = MatchRule(strict=False, fallback=True, max_per_image=100)
ULTRALYTICS = MatchRule(strict=False, fallback=True, score_floor=0.001, max_per_image=300)


@dataclass
class ClassMatches:
    """Per-detection results of one class, in descending score order."""

    scores: np.ndarray  # (D,)
    tp: np.ndarray  # (D,) bool
    iou: np.ndarray  # (D,) IoU with the matched ground truth (0 for FP)
    n_gt: int


def match_class(
    det_boxes: dict[int, np.ndarray],
    det_scores: dict[int, np.ndarray],
    gt_boxes: dict[int, np.ndarray],
    iou_threshold: float,
    rule: MatchRule,
) -> ClassMatches:
    """Match one class's detections (per image id) to its ground truths (per image id)."""
    n_gt = int(sum(len(b) for b in gt_boxes.values()))
    entries = []  # (score, image_id, index within image)
    for image_id, scores in det_scores.items():
        order = np.argsort(-scores, kind="stable")
        if rule.max_per_image is not None:
            order = order[: rule.max_per_image]
        entries.extend(
            (float(scores[k]), image_id, int(k)) for k in order if scores[k] > rule.score_floor
        )
    entries.sort(key=lambda e: -e[0])  # stable
    ious = {
        image_id: iou_matrix(det_boxes[image_id], gt_boxes.get(image_id, np.zeros((0, 4))))
        for image_id in det_boxes
    }
    taken = {image_id: np.zeros(len(b), bool) for image_id, b in gt_boxes.items()}
    scores = np.array([e[0] for e in entries], dtype=np.float64)
    tp = np.zeros(len(entries), dtype=bool)
    matched_iou = np.zeros(len(entries), dtype=np.float64)
    for n, (_, image_id, k) in enumerate(entries):
        row = ious[image_id][k] if image_id in ious else np.zeros(0)
        if row.size == 0:
            continue
        used = taken[image_id]
        if rule.fallback:
            candidates = np.where(used, -1.0, row)
            g = int(np.argmax(candidates))
            best = candidates[g]
        else:
            g = int(np.argmax(row))
            best = row[g]
            if used[g]:
                continue
        ok = best > iou_threshold if rule.strict else best >= iou_threshold
        if ok and best >= 0:
            used[g] = True
            tp[n] = True
            matched_iou[n] = best
    return ClassMatches(scores, tp, matched_iou, n_gt)


def precision_recall(m: ClassMatches) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative precision TP/(TP+FP) and recall TP/n_gt along the score order."""
    tp = np.cumsum(m.tp)
    fp = np.cumsum(~m.tp)
    precision = tp / np.maximum(tp + fp, 1)
    recall = tp / m.n_gt if m.n_gt else np.zeros_like(precision)
    return precision, recall
