"""Box voting in the SSD postprocessing: the equation on hand-made boxes, and the export
option that turns it on in the card."""

import numpy as np
import onnx
import pytest

from detservo.export.runtime import OnnxModel, box_voting, ssd_postprocess


def test_box_voting_is_the_score_weighted_mean_of_the_overlapping_candidates():
    boxes = np.array(
        [
            [0.0, 0.0, 10.0, 10.0],  # kept, class 0, score 0.9
            [2.0, 0.0, 12.0, 10.0],  # IoU 80 / 120 = 0.667 with it: votes
            [5.0, 0.0, 15.0, 10.0],  # IoU 50 / 150 = 0.333: does not
            [0.0, 0.0, 10.0, 10.0],  # the same box, another class: does not
        ]
    )
    scores = np.array([0.9, 0.3, 0.8, 0.5])
    labels = np.array([0, 0, 0, 1])
    voted = box_voting(np.array([0, 3]), boxes, scores, labels, iou=0.6)
    # (0.9 (0, 0, 10, 10) + 0.3 (2, 0, 12, 10)) / 1.2
    np.testing.assert_allclose(voted[0], [0.5, 0.0, 10.5, 10.0])
    np.testing.assert_allclose(voted[1], boxes[3])  # alone in its class
    # at IoU 0.3 the third box votes too
    wide = box_voting(np.array([0]), boxes, scores, labels, iou=0.3)
    np.testing.assert_allclose(wide[0], (0.9 * boxes[0] + 0.3 * boxes[1] + 0.8 * boxes[2]) / 2.0)


def test_voting_keeps_the_detections_and_their_scores():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 200, (300, 2))
    boxes = np.hstack([xy, xy + rng.uniform(5, 40, (300, 2))]).astype(np.float32)
    scores = rng.uniform(0, 1, (300, 3)).astype(np.float32)
    plain = ssd_postprocess(boxes, scores, 0.2, 0.5, 300, 100)
    voted = ssd_postprocess(boxes, scores, 0.2, 0.5, 300, 100, voting_iou=0.5)
    np.testing.assert_array_equal(plain[1], voted[1])
    np.testing.assert_array_equal(plain[2], voted[2])
    assert not np.allclose(plain[0], voted[0])


def test_export_with_box_voting_seals_it_in_the_card(ssd_checkpoint, toy_ds, tmp_path, cli):
    out = tmp_path / "voted.onnx"
    r = cli("export", ssd_checkpoint, "--out", out, "--box-voting", 0.6)
    assert r.code == 0, r.err
    model = OnnxModel(out)
    assert model.card["postprocess"]["box_voting_iou"] == 0.6 and model.box_voting_iou == 0.6
    assert model.card["parity"]["detections_compared"] > 0  # against torch, before voting
    r = cli("export", ssd_checkpoint, "--out", tmp_path / "bad.onnx", "--box-voting", 1.5)
    assert r.code == 1 and "box voting IoU must be in (0, 1]" in r.err
    assert not (tmp_path / "bad.onnx").exists()


@pytest.mark.parametrize("value", [-0.1, 1.2, "high"])
def test_a_card_with_a_bad_voting_iou_is_refused(value):
    from detservo.errors import DetservoError
    from detservo.export.card import validate_card

    card = {
        "format": "detservo-card/1",
        "onnx": "m.onnx",
        "sha256": "0" * 64,
        "graph": "ssd-raw",
        "input": {
            "width": 320,
            "height": 320,
            "layout": "NCHW",
            "dtype": "float32",
            "colour": "RGB",
            "scale": 1 / 255,
            "resize": "stretch to width x height, bilinear, half-pixel centres",
            "mean": [0.5] * 3,
            "std": [0.5] * 3,
            "normalisation_in_graph": True,
        },
        "classes": [{"name": "a", "width": None, "height": None}],
        "postprocess": {"score_threshold": 0.25, "nms_iou": 0.55, "max_detections": 100},
    }
    validate_card(card, where="m.json")
    card["postprocess"]["box_voting_iou"] = value
    with pytest.raises(DetservoError, match="box_voting_iou"):
        validate_card(card, where="m.json")


def test_a_model_sealed_before_box_voting_existed_still_loads(exported):
    """An export whose seal has no ``box_voting_iou`` (the shipped model's) loads with
    voting off; a card that adds voting to it is refused."""
    import json

    from detservo.errors import DetservoError
    from detservo.export.card import SEAL_KEY, sha256_file
    from detservo.export.onnx_export import add_metadata

    path, _ = exported
    meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
    seal = json.loads(meta[SEAL_KEY])
    del seal["postprocess"]["box_voting_iou"]
    add_metadata(path, {**meta, SEAL_KEY: json.dumps(seal)})
    card_file = path.with_suffix(".json")
    card = json.loads(card_file.read_text())
    card["sha256"] = sha256_file(path)
    del card["postprocess"]["box_voting_iou"]
    card_file.write_text(json.dumps(card))
    assert OnnxModel(path).box_voting_iou is None
    card["postprocess"]["box_voting_iou"] = 0.6
    card_file.write_text(json.dumps(card))
    with pytest.raises(DetservoError, match=r"box_voting_iou is 0\.6"):
        OnnxModel(path)
