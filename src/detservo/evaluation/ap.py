"""Average precision from a precision/recall curve, under four interpolations.

With recall r_1 <= ... <= r_D and precision p_1..p_D along the score order, the
monotone envelope is p~(r) = max_{r' >= r} p(r').

- ``all_point`` (VOC2010+, darknet): AP = sum_i (r_i - r_{i-1}) p~(r_i), r_0 = 0.
- ``voc11`` (VOC2007): AP = 1/11 sum_{t in 0, 0.1, .., 1} p~(t), p~(t) = max_{r_i >= t} p_i (0 if none).
- ``coco101`` (pycocotools): AP = 1/101 sum_{t in 0, 0.01, .., 1} p~(first r_i >= t) (0 if none).
- ``ultralytics``: the envelope of [1, p, 0] over [0, r, 1], sampled by linear
  interpolation at 101 points and integrated with the trapezoid rule.
"""

from __future__ import annotations

import numpy as np


def envelope(precision: np.ndarray) -> np.ndarray:
    """p~_i = max_{j >= i} p_j."""
    return np.maximum.accumulate(precision[::-1])[::-1] if len(precision) else precision


def ap_all_point(precision: np.ndarray, recall: np.ndarray) -> float:
    if len(precision) == 0:
        return 0.0
    env = envelope(precision)
    r = np.concatenate([[0.0], recall])
    return float(np.sum((r[1:] - r[:-1]) * env))


def ap_voc11(precision: np.ndarray, recall: np.ndarray) -> float:
    total = 0.0
    for t in np.linspace(0, 1, 11):
        mask = recall >= t - 1e-12
        total += float(precision[mask].max()) if mask.any() else 0.0
    return total / 11


def ap_coco101(precision: np.ndarray, recall: np.ndarray) -> float:
    if len(precision) == 0:
        return 0.0
    env = envelope(precision)
    thresholds = np.linspace(0, 1, 101)
    idx = np.searchsorted(recall, thresholds, side="left")
    sampled = np.where(idx < len(env), env[np.minimum(idx, len(env) - 1)], 0.0)
    return float(sampled.mean())


def ap_ultralytics(precision: np.ndarray, recall: np.ndarray) -> float:
    if len(precision) == 0:  # no detections: Ultralytics skips the class (AP 0), not 0.5
        return 0.0
    mrec = np.concatenate([[0.0], recall, [1.0]])
    mpre = envelope(np.concatenate([[1.0], precision, [0.0]]))
    x = np.linspace(0, 1, 101)
    return float(np.trapezoid(np.interp(x, mrec, mpre), x))


AP_FUNCTIONS = {
    "all_point": ap_all_point,
    "voc11": ap_voc11,
    "coco101": ap_coco101,
    "ultralytics": ap_ultralytics,
}
