"""The card's calibration is sealed to its model and bounded: a width ratio edited by hand
(inside the range or out of it), a calibration without its seal, or one copied from
another model's card is refused when the card is read, in one line naming the card and
the field. On copies of the shipped cards; needs no torch."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from detservo.errors import DetservoError
from detservo.export.card import (
    WIDTH_RATIO_RANGE,
    calibration_seal,
    read_card,
    sealed_calibration,
)

EXPORT = Path(__file__).resolve().parents[2] / "export"
CANDIDATE = EXPORT / "candidates" / "ssdlite-rcll-step8.json"  # a calibrated card, tracked
RECALIBRATE = "run detservo calibrate --model MODEL.onnx again"


@pytest.fixture
def calibrated(tmp_path):
    """A copy of the calibrated candidate's card: (path, card)."""
    path = tmp_path / CANDIDATE.name
    shutil.copy(CANDIDATE, path)
    return path, json.loads(path.read_text())


def test_the_seal_is_the_sha256_of_the_ratios_and_the_model_by_hand():
    import hashlib

    ratios = {"workpiece": 1.03, "conveyor": None}
    text = '{"onnx_sha256":"ab","width_ratio":{"conveyor":null,"workpiece":1.03}}'
    assert calibration_seal("ab", ratios) == hashlib.sha256(text.encode()).hexdigest()
    assert calibration_seal("ac", ratios) != calibration_seal("ab", ratios)


def test_the_tracked_calibrated_card_reads(calibrated):
    path, _ = calibrated
    assert read_card(path)["calibration"]["width_ratio"]["workpiece"] == 1.0302


@pytest.mark.parametrize("value", [1.9, 1.1, 1.0, None])
def test_a_hand_edited_ratio_is_refused(calibrated, value):
    """1.9 is also out of range (refused as that); 1.1 and 1.0 are plausible ratios and
    null a class not measured: only the seal tells them from the measured 1.0302."""
    path, card = calibrated
    card["calibration"]["width_ratio"]["workpiece"] = value
    path.write_text(json.dumps(card, indent=2))
    with pytest.raises(DetservoError) as info:
        read_card(path)
    if value == 1.9:
        expected = (
            "card field calibration.width_ratio.workpiece must be a number in [0.8, 1.25], not 1.9"
        )
    else:
        expected = (
            "refused: card field calibration.width_ratio does not match calibration.seal "
            f"(edited by hand, or another model's calibration); {RECALIBRATE}"
        )
    assert str(info.value) == f"{path}: {expected}"


def test_a_ratio_given_to_another_class_is_refused(calibrated):
    path, card = calibrated
    card["calibration"]["width_ratio"]["conveyor"] = 0.98  # measured, not applied
    path.write_text(json.dumps(card, indent=2))
    with pytest.raises(DetservoError, match=r"does not match calibration\.seal"):
        read_card(path)


def test_a_calibration_without_its_seal_is_refused(calibrated):
    path, card = calibrated
    del card["calibration"]["seal"]
    path.write_text(json.dumps(card, indent=2))
    with pytest.raises(DetservoError) as info:
        read_card(path)
    assert str(info.value) == (
        f"{path}: card field calibration.seal is absent: the calibration was not written by "
        f"detservo calibrate; {RECALIBRATE}"
    )


def test_a_calibration_copied_from_another_models_card_is_refused(calibrated, tmp_path):
    _, candidate = calibrated
    path = tmp_path / "ssdlite-rcll.json"
    card = json.loads((EXPORT / "ssdlite-rcll.json").read_text())
    assert card["classes"] == candidate["classes"] and card["sha256"] != candidate["sha256"]
    card["calibration"] = candidate["calibration"]
    path.write_text(json.dumps(card, indent=2))
    with pytest.raises(DetservoError, match=r"does not match calibration\.seal"):
        read_card(path)
    card["calibration"] = sealed_calibration(card, candidate["calibration"])  # measured for it
    path.write_text(json.dumps(card, indent=2))
    assert read_card(path)["calibration"]["width_ratio"]["workpiece"] == 1.0302


@pytest.mark.parametrize(
    ("value", "accepted"),
    [
        (WIDTH_RATIO_RANGE[0], True),
        (WIDTH_RATIO_RANGE[1], True),
        (0.79, False),
        (1.26, False),
        (1.9, False),
        (0.5, False),
    ],
)
def test_a_sealed_ratio_outside_the_plausible_range_is_refused(calibrated, value, accepted):
    """The range holds even for a sealed ratio (a measurement gone wrong)."""
    path, card = calibrated
    block = {**card["calibration"], "width_ratio": {"workpiece": value}}
    card["calibration"] = sealed_calibration(card, block)
    path.write_text(json.dumps(card, indent=2))
    if accepted:
        assert read_card(path)["calibration"]["width_ratio"]["workpiece"] == value
        return
    with pytest.raises(DetservoError) as info:
        read_card(path)
    assert str(info.value) == (
        f"{path}: card field calibration.width_ratio.workpiece must be a number in "
        f"[0.8, 1.25], not {value}"
    )


def test_int8_export_of_a_calibrated_model_leaves_the_calibration_behind(exported, toy_ds):
    """The calibration measured the float model's boxes and is sealed to its file: the
    INT8 model's card has none (its boxes are its own to measure), and loads."""
    pytest.importorskip("onnx")
    from detservo.export.quantize import quantize_export

    path, card = exported
    block = {"width_ratio": {name: None for name in (c["name"] for c in card["classes"])}}
    block["width_ratio"][card["classes"][0]["name"]] = 1.04
    card = {**card, "calibration": sealed_calibration(card, block)}
    path.with_suffix(".json").write_text(json.dumps(card, indent=2))
    assert read_card(path.with_suffix(".json"))["calibration"]["width_ratio"]
    int8 = quantize_export(path, toy_ds / "images", measure_speed=False)
    assert "calibration" not in int8
    assert "calibration" not in read_card(path.with_name("fast-int8.json"))
