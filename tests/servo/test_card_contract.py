"""The handoff card on the robot side: its fields are checked by type and range when it
is read, and the ONNX file's copy of them (``detservo.card`` metadata) refuses a card
edited after export. On a copy of the shipped model; needs no torch."""

from __future__ import annotations

import json

import numpy as np
import pytest

from detservo.errors import DetservoError
from detservo.export.card import SEAL_KEY, SEALED_LATER, read_card, robot_fields, sha256_file
from detservo.servo.detector import Detector


def _set(card: dict, field: str, value) -> None:
    """Set (or, for value ``...``, delete) a dotted field such as ``classes[0].width``."""
    *parents, last = field.replace("[", ".").replace("]", "").split(".")
    node = card
    for key in parents:
        node = node[int(key)] if key.isdigit() else node[key]
    if value is ...:
        del node[last]
    elif last.isdigit():
        node[int(last)] = value
    else:
        node[last] = value


BAD_FIELDS = [
    ("classes[0].width", -1, "must be a size in metres > 0, or null where unknown, not -1"),
    ("classes[1].height", 0, "must be a size in metres > 0, or null where unknown, not 0"),
    ("classes[2].width", True, "must be a size in metres > 0, or null where unknown, not True"),
    ("postprocess.score_threshold", "0.25", "must be a number in [0, 1], not '0.25'"),
    ("postprocess.score_threshold", float("nan"), "must be a number in [0, 1], not nan"),
    ("postprocess.nms_iou", ..., "must be a number in [0, 1], not absent"),
    ("postprocess.nms_iou", 1.5, "must be a number in [0, 1], not 1.5"),
    ("postprocess.max_detections", -5, "must be an integer >= 1, not -5"),
    ("postprocess.topk_candidates", 0, "must be an integer >= 1 (or null), not 0"),
    ("input", "x", "must be an object, not 'x'"),
    ("input.width", 320.5, "must be an integer >= 1, not 320.5"),
    ("input.colour", "BGR", "must be 'RGB', not 'BGR'"),
    ("input.layout", "CHW", "must be 'NCHW' for graph ssd-raw, not 'CHW'"),
    ("input.scale", 0, "must be a number > 0, not 0"),
    ("input.std", [0.5, 0, 0.5], "must be 3 numbers > 0, not [0.5, 0, 0.5]"),
    ("classes", [], "must be a non-empty list of {name, width, height}, not []"),
    ("classes[1].name", "workpiece", "must be a name no other class has, not 'workpiece'"),
]


@pytest.mark.parametrize(("field", "value", "problem"), BAD_FIELDS)
def test_a_card_field_of_the_wrong_type_or_range_is_refused(shipped_copy, field, value, problem):
    onnx_path, card_file, card = shipped_copy
    _set(card, field, value)
    card_file.write_text(json.dumps(card))
    expected = f"{card_file}: card field {field} {problem}"
    with pytest.raises(DetservoError) as info:
        read_card(card_file)
    assert str(info.value) == expected
    with pytest.raises(DetservoError) as info:  # the robot's loader reads it the same way
        Detector(onnx_path, threads=1)
    assert str(info.value) == expected


def test_an_edited_card_is_refused_naming_the_field(shipped_copy):
    """A size that passes the range check but is not the one exported (0.04 -> 0.05 m:
    the pick then misses its reach) is refused, and so is the robot's default threshold;
    the unedited pair loads, and fields the robot does not use may change (eval figures)."""
    onnx_path, card_file, card = shipped_copy
    original = json.dumps(card)
    for field, value, named, shown, exported in (
        ("classes[0].width", 0.05, "classes[0].width", "0.05", "0.04"),
        ("postprocess.score_threshold", 0.3, "postprocess.score_threshold", "0.3", "0.25"),
        ("input.mean", [0.485, 0.456, 0.406], "input.mean[0]", "0.485", "0.5"),
        ("classes[1].name", "cone", "classes[1].name", '"cone"', '"conveyor"'),
        ("postprocess.rpn_proposals", 300, "postprocess.rpn_proposals", "300", "null"),
    ):
        edited = json.loads(original)
        _set(edited, field, value)
        card_file.write_text(json.dumps(edited))
        with pytest.raises(DetservoError) as info:
            Detector(onnx_path, threads=1)
        assert str(info.value) == (
            f"{onnx_path}: refused: card field {named} is {shown}, the model was "
            f"exported with {exported} (an edited card, or another export's)"
        )
    edited = json.loads(original)
    edited["eval"] = None
    edited["provenance"]["note"] = "copied to the robot"
    card_file.write_text(json.dumps(edited))
    det = Detector(onnx_path, threads=1)
    assert det.classes[0].width == 0.04
    assert det(np.zeros((480, 640, 3), np.uint8)) is not None


def test_the_shipped_model_carries_its_cards_robot_fields(shipped_copy):
    onnx_path, _, card = shipped_copy
    det = Detector(onnx_path, threads=1)
    meta = det.model.session.get_modelmeta().custom_metadata_map
    sealed = json.loads(meta[SEAL_KEY])
    for key in SEALED_LATER:  # fields an older export's seal may lack (they read as off)
        sealed["postprocess"].setdefault(key, None)
    assert sealed == robot_fields(card)


def test_an_export_without_the_cards_copy_is_refused_with_how_to_re_export(shipped_copy):
    onnx = pytest.importorskip("onnx")
    onnx_path, card_file, card = shipped_copy
    m = onnx.load(str(onnx_path))
    kept = [(p.key, p.value) for p in m.metadata_props if p.key != SEAL_KEY]
    del m.metadata_props[:]
    for key, value in kept:
        entry = m.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.save(m, str(onnx_path))
    card["sha256"] = sha256_file(onnx_path)  # a consistent pair, only the copy missing
    card_file.write_text(json.dumps(card))
    with pytest.raises(DetservoError) as info:
        Detector(onnx_path, threads=1)
    assert str(info.value) == (
        f"{onnx_path}: refused: the ONNX file holds no copy of the card's robot fields "
        f"({SEAL_KEY} metadata), so an edited card cannot be told apart; re-export it: "
        "detservo export CHECKPOINT --out NAME.onnx --overwrite"
    )


def test_a_score_threshold_out_of_range_is_refused(shipped_copy):
    onnx_path, _, _ = shipped_copy
    for bad in (float("nan"), -0.1, 1.5, True):
        with pytest.raises(DetservoError, match=r"score threshold must be in \[0, 1\]"):
            Detector(onnx_path, threads=1, score_threshold=bad)
