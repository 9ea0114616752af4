"""The card's width calibration: how it is computed from box pairs, checked when read, and
applied by the robot's Detector. On a copy of the shipped model; needs no torch."""

from __future__ import annotations

import json

import numpy as np
import pytest

from detservo.errors import DetservoError
from detservo.export.card import read_card, sealed_calibration, width_ratios
from detservo.servo.detector import Detector, narrow_boxes
from detservo.sim.calibrate import BoxPair, frame_pairs, median_ratios, ratios_by_task, spread


def test_narrow_boxes_by_hand():
    boxes = [[100, 50, 200, 90], [10, 10, 30, 40]]
    out = narrow_boxes(boxes, [0, 1], [1.25, 1.0])
    # class 0: centre 150, width 100 / 1.25 = 80; class 1 untouched; heights kept
    np.testing.assert_allclose(out, [[110, 50, 190, 90], [10, 10, 30, 40]])
    assert narrow_boxes(np.zeros((0, 4)), [], [1.1]).shape == (0, 4)


def test_frame_pairs_and_ratios_by_hand():
    widths = [0.04, 0.03, None]
    fx = 600.0
    truths = [
        (1, 0, np.array([100.0, 100, 220, 200])),  # 120 px: 600 * 0.04 / 120 = 0.2 m
        (2, 1, np.array([300.0, 100, 330, 130])),  # 30 px: 0.6 m
        (3, 2, np.array([400.0, 100, 500, 130])),  # no width: skipped
        (4, 0, np.array([10.0, 10, 50, 50])),  # no model box overlaps it
    ]
    dets = [
        ((97.0, 100.0, 223.0, 200.0), 0, 0.9),  # 126 / 120 = 1.05
        ((301.0, 100.0, 331.0, 130.0), 1, 0.8),  # 30 / 30
        ((400.0, 100.0, 500.0, 130.0), 0, 0.7),  # wrong class for truth 3
    ]
    pairs = frame_pairs(dets, truths, widths, fx)
    assert [(p.class_id, round(p.range_m, 6)) for p in pairs] == [(0, 0.2), (1, 0.6)]
    assert pairs[0].width_ratio == pytest.approx(1.05)
    more = [*pairs, BoxPair(0, (0, 0, 100, 10), (0, 0, 110, 10), 0.3)]  # ratio 1.10
    got = median_ratios(more, ["workpiece", "conveyor", "slide"], max_depth=0.35, min_pairs=2)
    assert got["workpiece"]["pairs"] == 2
    assert got["workpiece"]["width_ratio"] == pytest.approx(1.075)  # median of 1.05, 1.10
    assert got["conveyor"] == {"pairs": 0, "width_ratio": None, "p10": None, "p90": None}
    assert got["slide"]["width_ratio"] is None


def test_spread_takes_every_task_in_turn_and_never_repeats_an_attempt():
    # (start, task): (0, 0), (1, 1), (1, 0), (2, 1); index = start * 2 + task
    assert spread(4, starts=3, tasks=2) == [0, 3, 2, 5]
    got = spread(100, starts=10, tasks=10)
    assert sorted(got) == list(range(100))
    assert [k % 10 for k in got[:30]] == list(range(10)) * 3  # tasks in turn
    assert len({k // 10 for k in got[:10]}) == 10  # the first ten from ten starts
    assert spread(5, starts=1, tasks=5) == [0, 1, 2, 3, 4]


def test_ratios_by_task_by_hand():
    pairs = [
        BoxPair(0, (0, 0, 100, 10), (0, 0, 104, 10), 0.2, "pick:a"),  # 1.04
        BoxPair(0, (0, 0, 100, 10), (0, 0, 106, 10), 0.2, "pick:a"),  # 1.06
        BoxPair(0, (0, 0, 100, 10), (0, 0, 98, 10), 0.3, "pick:b"),  # 0.98
        BoxPair(0, (0, 0, 100, 10), (0, 0, 150, 10), 0.9, "pick:b"),  # beyond max_depth
    ]
    got = ratios_by_task(pairs, ["workpiece", "conveyor"], max_depth=0.35)
    assert got == {
        "workpiece": {
            "pick:a": {"pairs": 2, "width_ratio": 1.05},
            "pick:b": {"pairs": 1, "width_ratio": 0.98},
        }
    }


def test_detector_divides_each_width_by_its_class_ratio(shipped_copy):
    onnx_path, card_file, card = shipped_copy
    block = {"width_ratio": {"workpiece": 1.05, "conveyor": 0.95, "slide": None}}
    card["calibration"] = sealed_calibration(card, block)
    card_file.write_text(json.dumps(card))
    assert width_ratios(read_card(card_file)) == [1.05, 0.95, 1.0]
    frame = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    det = Detector(onnx_path, threads=1, score_threshold=0.001)
    raw = Detector(onnx_path, threads=1, score_threshold=0.001, calibrated=False)
    got, plain = det(frame), raw(frame)
    assert len(got) == len(plain) > 0
    seen = set()
    for g, p in zip(got, plain, strict=True):
        r = (1.05, 0.95, 1.0)[p.class_id]
        assert g.class_id == p.class_id and g.score == p.score
        assert g.box[2] - g.box[0] == pytest.approx((p.box[2] - p.box[0]) / r)
        assert g.box[0] + g.box[2] == pytest.approx(p.box[0] + p.box[2])
        assert (g.box[1], g.box[3]) == (p.box[1], p.box[3])
        seen.add(p.class_id)
    assert seen, "no detections to compare"
    # detect_raw is what eval scores: the boxes as the model gives them
    np.testing.assert_allclose(det.detect_raw(frame).boxes, raw.detect_raw(frame).boxes)


BAD_CALIBRATION = [
    ("x", "card field calibration must be an object, not 'x'"),
    ({"width_ratio": [1.0]}, "card field calibration.width_ratio must be an object"),
    (
        {"width_ratio": {"workpiece": 3.0}},
        "card field calibration.width_ratio.workpiece must be a number in [0.8, 1.25], not 3.0",
    ),
    (
        {"width_ratio": {"workpiece": "1.0"}},
        "card field calibration.width_ratio.workpiece must be a number in [0.8, 1.25], not '1.0'",
    ),
    (
        {"width_ratio": {"puck": 1.0}},
        "card field calibration.width_ratio names class 'puck', which the card does not have",
    ),
]


@pytest.mark.parametrize(("block", "problem"), BAD_CALIBRATION)
def test_a_bad_calibration_is_refused_naming_the_field(shipped_copy, block, problem):
    onnx_path, card_file, card = shipped_copy
    card["calibration"] = block
    card_file.write_text(json.dumps(card))
    with pytest.raises(DetservoError) as info:
        Detector(onnx_path, threads=1)
    assert str(info.value).startswith(f"{card_file}: {problem}")
    assert "\n" not in str(info.value)


@pytest.mark.slow
def test_calibrate_cli_measures_writes_the_card_and_the_detector_applies_it(shipped_copy, tmp_path):
    from detservo.cli import main

    onnx_path, card_file, card = shipped_copy
    out = tmp_path / "cal"
    args = ["calibrate", "--model", str(onnx_path), "--attempts", "1", "--min-pairs", "5"]
    assert main([*args, "--out", str(out)]) == 0
    block = read_card(card_file)["calibration"]
    dump = json.loads((out / "calibration.json").read_text())
    assert dump["calibration"] == block
    assert set(dump["by_task"]["workpiece"]) == {p["task"] for p in dump["pairs"]} != {""}
    # the ratio is the median of the recorded pairs within the range (an invariant)
    close = [p["width_ratio"] for p in dump["pairs"] if p["class_id"] == 0 and p["range_m"] <= 0.35]
    assert block["pairs"]["workpiece"] == len(close) >= 5
    assert block["width_ratio"]["workpiece"] == pytest.approx(np.median(close), abs=1e-4)
    assert 0.8 < block["width_ratio"]["workpiece"] < 1.25
    # by default the card takes the robot's workpiece class only; the rest is reported
    assert block["width_ratio"]["conveyor"] is None and block["width_ratio"]["slide"] is None
    assert set(block["measured"]) == {"workpiece", "conveyor", "slide"}
    assert block["measured"]["workpiece"] == block["width_ratio"]["workpiece"]
    for p in dump["pairs"]:  # each pair's ratio is its own boxes' widths
        b, t = p["box"], p["true_box"]
        assert p["width_ratio"] == pytest.approx((b[2] - b[0]) / (t[2] - t[0]))
    # the other fields of the card are kept as they were
    kept = {k: v for k, v in read_card(card_file).items() if k != "calibration"}
    assert kept == {k: v for k, v in card.items() if k != "calibration"}


def test_calibrate_cli_refuses_a_bad_range_before_any_work(shipped_copy, capsys):
    from detservo.cli import main

    onnx_path, card_file, card = shipped_copy
    assert main(["calibrate", "--model", str(onnx_path), "--max-depth", "9"]) == 1
    assert "--max-depth must be in (0, 5] metres, got 9.0" in capsys.readouterr().err
    assert main(["calibrate", "--model", str(onnx_path), "--attempts", "101"]) == 1
    assert capsys.readouterr().err == "error: --attempts must be between 1 and 100, got 101\n"
    assert json.loads(card_file.read_text()) == card


def test_calibrate_refuses_a_model_without_the_robots_workpiece_class(exported, capsys):
    from detservo.cli import main

    path, _ = exported  # classes disc, block, wedge
    assert main(["calibrate", "--model", str(path)]) == 1
    err = capsys.readouterr().err
    assert "the robot's tracking.workpiece_class workpiece: not a class of the model" in err
    assert "(disc, block, wedge)" in err and len(err.strip().splitlines()) == 1
    assert main(["calibrate", "--model", str(path), "--class", "puck"]) == 1
    assert "--class puck: not a class of the model" in capsys.readouterr().err
