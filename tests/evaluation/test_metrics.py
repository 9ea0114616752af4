"""AP conventions: hand-computed cases and parity with pycocotools."""

import numpy as np
import pytest

from detservo.datasets.canonical import Split
from detservo.evaluation.ap import ap_all_point, ap_coco101, ap_voc11
from detservo.evaluation.matching import COCO, DARKNET, match_class, precision_recall
from detservo.evaluation.metrics import coco_block, evaluate, group_by_class


def make_split(gt_per_image, n_classes=2, size=(100, 100)):
    images, anns = [], []
    for i, boxes in enumerate(gt_per_image, start=1):
        images.append({"id": i, "file_name": f"{i}.png", "width": size[0], "height": size[1]})
        for c, (x0, y0, x1, y1) in boxes:
            anns.append(
                {
                    "id": len(anns) + 1,
                    "image_id": i,
                    "category_id": c,
                    "bbox": [x0, y0, x1 - x0, y1 - y0],
                    "area": (x1 - x0) * (y1 - y0),
                    "iscrowd": 0,
                }
            )
    cats = [{"id": c, "name": f"c{c}"} for c in range(n_classes)]
    return Split("test", None, {"images": images, "annotations": anns, "categories": cats})


def det(image_id, c, box, score):
    x0, y0, x1, y1 = box
    return {
        "image_id": image_id,
        "category_id": c,
        "bbox": [x0, y0, x1 - x0, y1 - y0],
        "score": score,
    }


def test_hand_computed_darknet_case():
    # image 1: two class-0 objects; image 2: one class-0 object
    split = make_split([[(0, (0, 0, 10, 10)), (0, (50, 50, 60, 60))], [(0, (20, 20, 40, 40))]])
    preds = [
        det(1, 0, (0, 0, 10, 10), 0.9),  # TP (IoU 1)
        det(1, 0, (0, 0, 10, 10), 0.8),  # duplicate: FP (no fall-back to the other object)
        det(2, 0, (20, 20, 40, 38), 0.7),  # TP at 0.5 (IoU 0.9), FP at 0.95
        det(1, 0, (70, 70, 80, 80), 0.3),  # FP
        det(1, 0, (50, 50, 60, 60), 0.2),  # TP
    ]
    result = evaluate(split, preds, ["c0", "c1"])
    dk = result["darknet"]["0.5"]
    # precision 1, 1/2, 2/3, 2/4, 3/5 at recall 1/3, 1/3, 2/3, 2/3, 1
    # envelope: 1, 2/3, 2/3, 3/5, 3/5 -> AP = 1/3 * 1 + 1/3 * 2/3 + 1/3 * 3/5
    assert dk["ap"]["c0"] == pytest.approx(1 / 3 + 2 / 9 + 1 / 5)
    assert dk["ap"]["c1"] == 0.0  # no ground truth: counts 0 in the darknet mean
    assert dk["map"] == pytest.approx((1 / 3 + 2 / 9 + 1 / 5) / 2)
    # score > 0.25: 4 detections, TP 2, FP 2, FN 1
    assert dk["precision"] == pytest.approx(0.5) and dk["recall"] == pytest.approx(2 / 3)
    assert dk["f1"] == pytest.approx(2 * 0.5 * (2 / 3) / (0.5 + 2 / 3))
    assert dk["avg_iou"] == pytest.approx((1.0 + 0.9) / 4)
    # keeping all five (score >= 0.2: P 3/5, R 1) beats every higher threshold
    assert dk["best_f1"]["score"] == pytest.approx(0.2)
    assert dk["best_f1"]["f1"] == pytest.approx(0.75)
    assert dk["operating_point"] is None  # no card, no robot floor
    # at a card's floor of 0.5: 0.9 TP, 0.8 FP, 0.7 TP -> TP 2, FP 1, FN 1
    at = evaluate(split, preds, ["c0", "c1"], operating_score=0.5)["darknet"]["0.5"]
    assert at["operating_point"] == pytest.approx(
        {"score": 0.5, "precision": 2 / 3, "recall": 2 / 3, "f1": 2 / 3}
    )
    # at IoU 0.75 the 0.7 detection (IoU 0.9) still matches; at 0.95 it would not
    at75 = evaluate(split, preds, ["c0", "c1"], operating_score=0.5)["darknet"]["0.75"]
    assert at75["operating_point"]["f1"] == pytest.approx(2 / 3)
    # the floor is strict, as darknet's 0.25: a floor at a detection's score drops it
    strict = evaluate(split, preds, ["c0", "c1"], operating_score=0.7)["darknet"]["0.5"]
    assert strict["operating_point"]["precision"] == pytest.approx(1 / 2)
    assert strict["operating_point"]["recall"] == pytest.approx(1 / 3)


def test_strict_threshold_and_no_fallback_differ_from_coco():
    gt = {1: np.array([[0, 0, 10, 10], [0, 0, 10, 20]], float)}
    dets = {1: np.array([[0, 0, 10, 10], [0, 0, 10, 10]], float)}
    scores = {1: np.array([0.9, 0.8])}
    dk = match_class(dets, scores, gt, 0.5, DARKNET)
    co = match_class(dets, scores, gt, 0.5, COCO)
    assert dk.tp.tolist() == [True, False]  # best GT taken -> FP
    assert co.tp.tolist() == [True, True]  # falls back to the IoU-0.5 GT (>= 0.5)
    gt2 = {1: np.array([[0, 0, 10, 20]], float)}
    assert match_class({1: dets[1][:1]}, {1: scores[1][:1]}, gt2, 0.5, DARKNET).tp.tolist() == [
        False
    ]  # IoU exactly 0.5


def test_ap_interpolations_hand_computed():
    p = np.array([1.0, 0.5, 2 / 3])
    r = np.array([0.5, 0.5, 1.0])
    assert ap_all_point(p, r) == pytest.approx(0.5 * 1 + 0.5 * 2 / 3)
    assert ap_voc11(p, r) == pytest.approx((6 * 1 + 5 * 2 / 3) / 11)
    assert ap_coco101(p, r) == pytest.approx((51 * 1 + 50 * 2 / 3) / 101)


def random_case(seed, n_images=30, n_classes=3):
    rng = np.random.default_rng(seed)
    gts, preds = [], []
    for i in range(1, n_images + 1):
        boxes = []
        for _ in range(rng.integers(0, 5)):
            x0, y0 = rng.uniform(0, 150, 2)
            w, h = rng.uniform(8, 50, 2)
            boxes.append((int(rng.integers(0, n_classes)), (x0, y0, x0 + w, y0 + h)))
        gts.append(boxes)
        for c, (x0, y0, x1, y1) in boxes:
            for _ in range(rng.integers(0, 3)):
                j = rng.normal(0, 4, 4)
                box = (
                    x0 + j[0],
                    y0 + j[1],
                    max(x1 + j[2], x0 + j[0] + 1),
                    max(y1 + j[3], y0 + j[1] + 1),
                )
                preds.append(det(i, c, box, float(rng.uniform(0.01, 1))))
        for _ in range(rng.integers(0, 3)):
            x0, y0 = rng.uniform(0, 150, 2)
            preds.append(
                det(
                    i,
                    int(rng.integers(0, n_classes)),
                    (x0, y0, x0 + 30, y0 + 20),
                    float(rng.uniform(0.01, 1)),
                )
            )
    return make_split(gts, n_classes, (200, 200)), preds


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_coco_rule_matches_pycocotools(seed):
    split, preds = random_case(seed)
    names = ["c0", "c1", "c2"]
    reference = coco_block(split, preds, names)
    gt, dets = group_by_class(split, preds, 3)
    for t in ("0.5", "0.75"):
        for c, name in enumerate(names):
            m = match_class(dets[c][0], dets[c][1], dict(gt[c]), float(t), COCO)
            ours = ap_coco101(*precision_recall(m))
            assert ours == pytest.approx(reference[t]["ap"][name], abs=1e-9), (t, name)


def test_eval_cli_scores_perfect_predictions(canonical, cli, tmp_path):
    import json

    from detservo.datasets import load

    split = load(canonical)["val"]
    preds = [
        {
            "image_id": a["image_id"],
            "category_id": a["category_id"],
            "bbox": a["bbox"],
            "score": 0.9,
        }
        for a in split.annotations
    ]
    path = tmp_path / "p.json"
    path.write_text(json.dumps(preds))
    r = cli(
        "eval",
        "--predictions",
        path,
        "--data",
        canonical,
        "--split",
        "val",
        "--json",
        "--out",
        tmp_path / "ev",
    )
    assert r.code == 0, r.err
    m = json.loads(r.out)["models"][0]
    present = {
        n
        for n, c in zip(load(canonical).class_names, range(3), strict=True)
        if any(a["category_id"] == c for a in split.annotations)
    }
    for n in present:
        assert m["darknet"]["0.5"]["ap"][n] == pytest.approx(1.0)
        assert m["coco"]["0.5:0.95"]["ap"][n] == pytest.approx(1.0)
    assert (tmp_path / "ev" / "metrics.json").exists()
    preds[0]["image_id"] = 424242
    path.write_text(json.dumps(preds))
    r = cli("eval", "--predictions", path, "--data", canonical, "--split", "val")
    assert r.code == 1 and r.error_lines == [
        f"error: {path}: [0]: image_id 424242 is not an image of split 'val'"
    ]


def test_ties_in_score_keep_file_order():
    split = make_split([[(0, (0, 0, 10, 10))]], n_classes=1)
    fp_first = [det(1, 0, (50, 50, 60, 60), 0.9), det(1, 0, (0, 0, 10, 10), 0.9)]
    tp_first = [fp_first[1], fp_first[0]]
    # FP then TP: precision 0 then 1/2 at recall 1 -> AP 0.5; TP first: AP 1
    assert evaluate(split, fp_first, ["c0"])["darknet"]["0.5"]["ap"]["c0"] == pytest.approx(0.5)
    assert evaluate(split, tp_first, ["c0"])["darknet"]["0.5"]["ap"]["c0"] == pytest.approx(1.0)


def test_one_detection_overlapping_two_ground_truths():
    # GT a: x 0..10, GT b: x 4..14 (same rows). d1 = b overlaps a (IoU 6/14) and b (IoU 1): takes b.
    # d2 = a shifted right by 3: IoU 7/13 = 0.54 with a, 9/11 = 0.82 with b (taken).
    split = make_split([[(0, (0, 0, 10, 10)), (0, (4, 0, 14, 10))]], n_classes=1)
    preds = [det(1, 0, (4, 0, 14, 10), 0.9), det(1, 0, (3, 0, 13, 10), 0.8)]
    res = evaluate(split, preds, ["c0"])
    assert res["darknet"]["0.5"]["ap"]["c0"] == pytest.approx(0.5)  # d2 is FP: no fall-back to a
    assert res["coco"]["0.5"]["ap"]["c0"] == pytest.approx(1.0)  # COCO falls back: d2 matches a


def test_image_without_detections_limits_recall():
    split = make_split([[(0, (0, 0, 10, 10))], [(0, (0, 0, 10, 10))]], n_classes=1)
    res = evaluate(split, [det(1, 0, (0, 0, 10, 10), 0.9)], ["c0"])
    dk = res["darknet"]["0.5"]
    assert dk["ap"]["c0"] == pytest.approx(0.5)
    assert dk["recall"] == pytest.approx(0.5) and dk["precision"] == pytest.approx(1.0)
    assert res["coco"]["0.5"]["ap"]["c0"] == pytest.approx(
        51 / 101
    )  # 101-point sampling up to r = 0.5


def test_coco_ap_by_box_size_hand_case():
    # image 1 (640 x 480): a 10 x 10 object (tiny) found exactly, a 200 x 200 one (large)
    # missed; a detection far from both is a false positive of the medium bin (40 x 40)
    split = make_split(
        [[(0, (0, 0, 10, 10)), (0, (300, 200, 500, 400))]], n_classes=1, size=(640, 480)
    )
    preds = [det(1, 0, (0, 0, 10, 10), 0.9), det(1, 0, (100, 300, 140, 340), 0.8)]
    by = coco_block(split, preds, ["c0"])["by_size"]
    assert by["tiny"]["size_px"] == [0, 16] and by["tiny"]["n_gt"] == 1
    assert by["tiny"]["0.5"] == pytest.approx(1.0) and by["tiny"]["0.75"] == pytest.approx(1.0)
    assert by["large"]["n_gt"] == 1 and by["large"]["0.5"] == 0.0
    assert by["small"]["n_gt"] == 0 and by["small"]["0.5"] is None
    assert by["medium"]["0.5"] is None  # detections but no ground truth: no AP
    # the all-sizes AP is unchanged by the extra bins: one of two found, at the top score
    assert coco_block(split, preds, ["c0"])["0.5"]["map"] == pytest.approx(0.5, abs=0.01)
