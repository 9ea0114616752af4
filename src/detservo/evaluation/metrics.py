"""The evaluation table from ground truth and detections (COCO results format).

``darknet`` block (the paper's Table 1, as darknet's ``detector map`` computes it in
AlexeyAB's fork, ``validate_detector_map``):
per IoU threshold t in {0.5, 0.75}, AP per class with the darknet match rule
(IoU > t, no fall-back, score > 0.005) and all-point interpolation; mAP over all
classes (a class without ground truth counts 0); precision, recall, F1 and average
IoU of the detections with score > 0.25, micro-averaged (TP, FP summed over
classes, FN = ground truths - TP, avg IoU = sum of TP IoUs / (TP + FP)); the same
P, R and F1 at the model's operating score (``operating_point``: an export card's
``score_threshold``, the robot's floor; null for a model without one); and the score
that maximises F1 (``best_f1``).

``coco`` block: pycocotools' COCOeval (IoU >= t, fall-back to the best unmatched
ground truth, 100 detections per image, 101-point interpolation, crowd regions
ignored, classes without ground truth left out of the mean) at 0.5, 0.75 and the
mean over 0.50:0.05:0.95; and ``coco["by_size"]``: the same AP@0.5 and AP@0.75 over
ground truths (and detections) of one size, size = sqrt(box area) in pixels of the
original image, in the bins of ``SIZE_BINS`` (COCO's small / medium / large at 32 and
96 px, with small split at 16 px into tiny and small).

``conventions`` (optional): VOC 11-point and Ultralytics-style AP from the same
matcher with their own rules, to show where the numbers differ.

``degenerate_boxes``: the detections whose box has zero width or height (a box
clipped at the frame's edge); they overlap nothing, so every convention scores them as
false positives.
"""

from __future__ import annotations

import contextlib
import io
from collections import defaultdict
from collections.abc import Sequence
from typing import Any

import numpy as np

from detservo.datasets.boxes import xywh_to_xyxy
from detservo.datasets.canonical import Split
from detservo.evaluation.ap import ap_all_point, ap_ultralytics, ap_voc11
from detservo.evaluation.matching import (
    DARKNET,
    ULTRALYTICS,
    ClassMatches,
    MatchRule,
    match_class,
    precision_recall,
)
from detservo.evaluation.predictions import count_degenerate

THRESHOLDS = (0.5, 0.75)
SIZE_BINS = {"tiny": (0, 16), "small": (16, 32), "medium": (32, 96), "large": (96, 1e5)}
"""Box size bins, sqrt(area) in pixels: [lo, hi)."""
REPORT_SCORE = 0.25


def group_by_class(split: Split, predictions: Sequence[dict], n_classes: int):
    """Per class: ground-truth boxes per image (crowd left out), and detections per image."""
    gt = [defaultdict(lambda: np.zeros((0, 4))) for _ in range(n_classes)]
    for rec in split.images:
        anns = [a for a in split.annotations_of(rec["id"]) if not a.get("iscrowd", 0)]
        for c in range(n_classes):
            boxes = [a["bbox"] for a in anns if a["category_id"] == c]
            if boxes:
                gt[c][rec["id"]] = xywh_to_xyxy(boxes)
    det_boxes = [defaultdict(list) for _ in range(n_classes)]
    det_scores = [defaultdict(list) for _ in range(n_classes)]
    for p in predictions:
        c = int(p["category_id"])
        if 0 <= c < n_classes:
            det_boxes[c][p["image_id"]].append(p["bbox"])
            det_scores[c][p["image_id"]].append(float(p["score"]))
    dets = []
    for c in range(n_classes):
        boxes = {i: xywh_to_xyxy(b) for i, b in det_boxes[c].items()}
        scores = {i: np.asarray(s, dtype=np.float64) for i, s in det_scores[c].items()}
        dets.append((boxes, scores))
    return gt, dets


def _match_all(gt, dets, t: float, rule: MatchRule) -> list[ClassMatches]:
    return [match_class(d[0], d[1], dict(g), t, rule) for g, d in zip(gt, dets, strict=True)]


def micro_prf(matches: list[ClassMatches], score: float) -> dict[str, float]:
    """Micro-averaged P, R, F1, avg IoU of the detections with score > ``score``."""
    tp = fp = 0
    iou_sum = 0.0
    n_gt = sum(m.n_gt for m in matches)
    for m in matches:
        keep = m.scores > score
        tp += int(m.tp[keep].sum())
        fp += int((~m.tp[keep]).sum())
        iou_sum += float(m.iou[keep & m.tp].sum())
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / n_gt if n_gt else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    avg_iou = iou_sum / (tp + fp) if tp + fp else 0.0
    return {
        "precision": precision,
        "recall": recall,
        "f1": f1,
        "avg_iou": avg_iou,
        "tp": tp,
        "fp": fp,
        "fn": n_gt - tp,
    }


def best_f1_threshold(matches: list[ClassMatches]) -> tuple[float | None, dict[str, float]]:
    """The score threshold s maximising micro F1 of the detections with score >= s."""
    scores = np.unique(np.concatenate([m.scores for m in matches])) if matches else np.zeros(0)
    best = (None, micro_prf(matches, np.inf))  # None: no detection, no threshold
    for s in scores:
        prf = micro_prf(matches, np.nextafter(s, -np.inf))
        if prf["f1"] > best[1]["f1"]:
            best = (float(s), prf)
    return best


def darknet_block(
    gt, dets, names: list[str], operating_score: float | None = None
) -> dict[str, Any]:
    out = {}
    for t in THRESHOLDS:
        matches = _match_all(gt, dets, t, DARKNET)
        ap = {
            name: ap_all_point(*precision_recall(m)) for name, m in zip(names, matches, strict=True)
        }
        prf = micro_prf(matches, REPORT_SCORE)
        best_s, best = best_f1_threshold(matches)
        out[str(t)] = {
            "ap": ap,
            "map": float(np.mean(list(ap.values()))),
            **{k: prf[k] for k in ("precision", "recall", "f1", "avg_iou")},
            "counts": {k: prf[k] for k in ("tp", "fp", "fn")},
            "best_f1": {"score": best_s, **{k: best[k] for k in ("precision", "recall", "f1")}},
            "operating_point": _operating_point(matches, operating_score),
        }
    return out


def _operating_point(matches: list[ClassMatches], score: float | None) -> dict | None:
    """P, R, F1 of the detections with score > ``score`` (the robot's floor), or None."""
    if score is None:
        return None
    prf = micro_prf(matches, score)
    return {"score": float(score), **{k: prf[k] for k in ("precision", "recall", "f1")}}


def conventions_block(gt, dets, names: list[str]) -> dict[str, Any]:
    """VOC 11-point (darknet matches) and Ultralytics (IoU >= t, fall-back) AP per class."""
    out: dict[str, Any] = {}
    for t in THRESHOLDS:
        dk = _match_all(gt, dets, t, DARKNET)
        ul = _match_all(gt, dets, t, ULTRALYTICS)
        voc = {n: ap_voc11(*precision_recall(m)) for n, m in zip(names, dk, strict=True)}
        ult = {n: ap_ultralytics(*precision_recall(m)) for n, m in zip(names, ul, strict=True)}
        with_gt = [n for n, m in zip(names, ul, strict=True) if m.n_gt]
        out[str(t)] = {
            "voc11": {"ap": voc, "map": float(np.mean(list(voc.values())))},
            "ultralytics": {
                "ap": ult,
                "map": float(np.mean([ult[n] for n in with_gt])) if with_gt else 0.0,
            },
        }
    return out


def coco_block(split: Split, predictions: Sequence[dict], names: list[str]) -> dict[str, Any]:
    """pycocotools COCOeval: AP per class at 0.5, 0.75 and 0.5:0.95, and their means."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    gt = COCO()
    gt.dataset = {k: v for k, v in split.to_coco().items() if k != "info"}
    with contextlib.redirect_stdout(io.StringIO()):
        gt.createIndex()
        dt = gt.loadRes([dict(p) for p in predictions]) if predictions else None
    blocks: dict[str, Any] = {k: {"ap": {}, "map": 0.0} for k in ("0.5", "0.75", "0.5:0.95")}
    if dt is None:
        return blocks | {"by_size": {}}
    ev = COCOeval(gt, dt, "bbox")
    ev.params.areaRng = [[0, 1e10]] + [[lo**2, hi**2] for lo, hi in SIZE_BINS.values()]
    ev.params.areaRngLbl = ["all", *SIZE_BINS]
    with contextlib.redirect_stdout(io.StringIO()):
        ev.evaluate()
        ev.accumulate()
    precision = ev.eval["precision"]  # [T, R, K, A, M]
    iou_thr = ev.params.iouThrs
    cat_ids = ev.params.catIds
    for key, sel in (
        ("0.5", np.isclose(iou_thr, 0.5)),
        ("0.75", np.isclose(iou_thr, 0.75)),
        ("0.5:0.95", np.ones_like(iou_thr, bool)),
    ):
        ap = {
            names[cid]: v
            for cid, v in zip(cat_ids, _class_aps(precision, sel, 0), strict=True)
            if v is not None
        }
        blocks[key] = {"ap": ap, "map": float(np.mean(list(ap.values()))) if ap else 0.0}
    blocks["by_size"] = _by_size(gt, precision, iou_thr)
    return blocks


def _class_aps(precision: np.ndarray, iou_sel, area: int) -> list[float | None]:
    """Per class, COCO AP = mean precision over the selected IoU thresholds and the 101
    recall points of area range ``area``; None for a class without ground truth there."""
    aps: list[float | None] = []
    for k in range(precision.shape[2]):
        p = precision[iou_sel, :, k, area, -1]
        valid = p[p > -1]
        aps.append(float(valid.mean()) if valid.size else None)
    return aps


def _by_size(gt, precision: np.ndarray, iou_thr: np.ndarray) -> dict[str, Any]:
    """Per size bin: ground truths, and COCO mAP@0.5 / @0.75 over the classes present in it."""
    areas = np.array([a["area"] for a in gt.dataset["annotations"] if not a.get("iscrowd", 0)])
    sel = {key: np.isclose(iou_thr, float(key)) for key in ("0.5", "0.75")}
    out: dict[str, Any] = {}
    for a, (label, (lo, hi)) in enumerate(SIZE_BINS.items(), start=1):
        row: dict[str, Any] = {
            "size_px": [lo, hi],
            "n_gt": int(((areas >= lo**2) & (areas < hi**2)).sum()),
        }
        for key, iou_sel in sel.items():
            aps = [v for v in _class_aps(precision, iou_sel, a) if v is not None]
            row[key] = float(np.mean(aps)) if aps else None
        out[label] = row
    return out


def evaluate(
    split: Split,
    predictions: Sequence[dict],
    names: list[str],
    conventions: bool = False,
    operating_score: float | None = None,
) -> dict[str, Any]:
    """The ``darknet`` and ``coco`` blocks of the eval JSON (and ``conventions`` if asked),
    and the count of ``degenerate_boxes``; ``operating_score`` is the score floor the model
    runs at on the robot (its card's), for ``darknet[t]["operating_point"]``."""
    gt, dets = group_by_class(split, predictions, len(names))
    result = {
        "darknet": darknet_block(gt, dets, names, operating_score),
        "coco": coco_block(split, predictions, names),
        "degenerate_boxes": count_degenerate(predictions),
    }
    if conventions:
        result["conventions"] = conventions_block(gt, dets, names)
    return result
