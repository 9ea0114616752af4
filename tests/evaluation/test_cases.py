"""Darknet-style AP on small hand-made cases; COCO numbers against pycocotools' own summary."""

import contextlib
import io

import numpy as np
import pytest

from detservo.evaluation.ap import ap_ultralytics
from detservo.evaluation.confusion import confusion_matrix
from detservo.evaluation.metrics import evaluate
from tests.evaluation.test_metrics import det, make_split, random_case

NAMES = ["c0", "c1"]


def test_ties_in_score_keep_file_order():
    # two ground truths; a TP and an FP tie at 0.9, a TP at 0.5
    split = make_split([[(0, (0, 0, 10, 10)), (0, (50, 50, 60, 60))]])
    tp, fp, tp2 = (
        det(1, 0, (0, 0, 10, 10), 0.9),
        det(1, 0, (80, 80, 90, 90), 0.9),
        det(1, 0, (50, 50, 60, 60), 0.5),
    )
    # TP first: precision 1, 1/2, 2/3 at recall 1/2, 1/2, 1 -> 1/2 * 1 + 1/2 * 2/3
    first = evaluate(split, [tp, fp, tp2], NAMES)["darknet"]["0.5"]["ap"]["c0"]
    assert first == pytest.approx(0.5 + 1 / 3)
    # FP first: precision 0, 1/2, 2/3 -> envelope 2/3 everywhere -> 2/3
    second = evaluate(split, [fp, tp, tp2], NAMES)["darknet"]["0.5"]["ap"]["c0"]
    assert second == pytest.approx(2 / 3)


def test_one_detection_overlapping_two_ground_truths():
    # two touching objects; a wide box covers both (IoU 0.5 + e with the left, less with the right)
    split = make_split([[(0, (0, 0, 10, 10)), (0, (10, 0, 20, 10))]])
    wide = det(1, 0, (0, 0, 14, 10), 0.9)  # IoU left 10/14 = 0.714, right 4/20 = 0.2
    right_dup = det(1, 0, (4, 0, 16, 10), 0.8)  # IoU left 6/16 = 0.375, right 6/16: both < 0.5
    right = det(1, 0, (10, 0, 20, 10), 0.7)
    r = evaluate(split, [wide, right_dup, right], NAMES)
    dk = r["darknet"]["0.5"]
    # matches: wide -> left (TP), right_dup FP, right TP: P 1, 1/2, 2/3, R 1/2, 1/2, 1
    assert dk["ap"]["c0"] == pytest.approx(0.5 + 1 / 3)
    assert dk["counts"] == {"tp": 2, "fp": 1, "fn": 0}
    # the wide box claims only one object: with it alone recall is 1/2
    alone = evaluate(split, [wide], NAMES)["darknet"]["0.5"]
    assert alone["ap"]["c0"] == pytest.approx(0.5) and alone["counts"]["fn"] == 1


def test_class_without_ground_truth_and_image_without_detections():
    # image 1: class 0 found; image 2: class 0 object, no detections at all; class 1 has no GT
    split = make_split([[(0, (0, 0, 10, 10))], [(0, (30, 30, 50, 50))]])
    preds = [det(1, 0, (0, 0, 10, 10), 0.9), det(1, 1, (60, 60, 70, 70), 0.8)]
    r = evaluate(split, preds, NAMES, conventions=True)
    dk = r["darknet"]["0.5"]
    assert dk["ap"] == {"c0": pytest.approx(0.5), "c1": 0.0}
    assert dk["map"] == pytest.approx(0.25)  # darknet: the class without GT counts 0
    # COCO leaves it out; 101 points: precision 1 at recall 0, 0.01, .., 0.5 -> 51 / 101
    assert r["coco"]["0.5"]["ap"] == {"c0": pytest.approx(51 / 101)}
    assert r["coco"]["0.5"]["map"] == pytest.approx(51 / 101)
    assert r["conventions"]["0.5"]["ultralytics"]["map"] == pytest.approx(
        r["conventions"]["0.5"]["ultralytics"]["ap"]["c0"]
    )


def test_ultralytics_class_without_detections_scores_zero():
    assert ap_ultralytics(np.zeros(0), np.zeros(0)) == 0.0
    # a perfect class: the appended (1, 0) end drags the last trapezoid (width 0.01) to
    # 0.005 below 1, Ultralytics' well-known 0.995 for perfect detections
    assert ap_ultralytics(np.array([1.0]), np.array([1.0])) == pytest.approx(0.995)


@pytest.mark.parametrize("seed", [3, 4])
def test_coco_map_equals_pycocotools_summary(seed):
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    split, preds = random_case(seed)
    names = ["c0", "c1", "c2"]
    ours = evaluate(split, preds, names)["coco"]
    gt = COCO()
    gt.dataset = {k: v for k, v in split.to_coco().items() if k != "info"}
    with contextlib.redirect_stdout(io.StringIO()):
        gt.createIndex()
        ev = COCOeval(gt, gt.loadRes([dict(p) for p in preds]), "bbox")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    assert ours["0.5:0.95"]["map"] == pytest.approx(ev.stats[0], abs=1e-12)
    assert ours["0.5"]["map"] == pytest.approx(ev.stats[1], abs=1e-12)
    assert ours["0.75"]["map"] == pytest.approx(ev.stats[2], abs=1e-12)


def test_confusion_matrix_hand_case():
    split = make_split([[(0, (0, 0, 10, 10)), (1, (50, 50, 60, 60)), (1, (80, 80, 90, 90))]])
    preds = [
        det(1, 0, (0, 0, 10, 10), 0.9),  # c0 right
        det(1, 0, (50, 50, 60, 60), 0.8),  # c1 object called c0
        det(1, 1, (20, 20, 30, 30), 0.7),  # background called c1
        det(1, 1, (80, 80, 90, 90), 0.1),  # below the score: the object is missed
    ]
    m = confusion_matrix(split, preds, 2, score=0.25, iou=0.5)
    assert m.tolist() == [[1, 0, 0], [1, 0, 1], [0, 1, 0]]
