"""The robot-side Detector gives the detections `detservo eval` scores, and fits VisualServo."""

import json

import cv2
import numpy as np
import pytest

from detservo.servo.api import VisualServo
from detservo.servo.detector import Detector
from detservo.servo.tracking import Detection


def test_detector_and_eval_agree(exported, toy_ds, tmp_path, cli):
    from detservo.datasets.canonical import load
    from detservo.evaluation.model_runners import EVAL_SCORE_FLOOR

    path, _ = exported
    r = cli(
        "eval",
        "--model",
        path,
        "--data",
        toy_ds,
        "--split",
        "val",
        "--out",
        tmp_path / "ev",
        "--no-speed",
        "--json",
    )
    assert r.code == 0, r.err
    preds = json.loads((tmp_path / "ev" / "predictions.json").read_text())
    split = load(toy_ds)["val"]
    det = Detector(path, colour="BGR", score_threshold=EVAL_SCORE_FLOOR)
    n = 0
    for i, rec in enumerate(split.images):
        bgr = cv2.imread(str(split.image_path(i)), cv2.IMREAD_COLOR)  # as a camera driver reads
        ours = det(bgr)
        theirs = [p for p in preds if p["image_id"] == rec["id"]]
        assert len(ours) == len(theirs) > 0
        for d, p in zip(ours, theirs, strict=True):
            x, y, w, h = p["bbox"]
            assert d.class_id == p["category_id"]
            assert d.score == pytest.approx(p["score"], abs=1e-7)
            np.testing.assert_allclose(d.box, [x, y, x + w, y + h], atol=1e-4)
            n += 1
    assert n > 0


def test_detector_fits_visual_servo(exported):
    path, _ = exported
    det = Detector(path, score_threshold=0.01)
    frame = np.full((480, 640, 3), 127, np.uint8)
    out = det(frame)
    assert all(isinstance(d, Detection) and len(d.box) == 4 for d in out)
    assert all(Detection.coerce(d) == d for d in out)
    vs = VisualServo(classes=det.classes, detector=det)
    assert vs.detector(frame) == out
    assert [c.name for c in vs.classes] == ["disc", "block", "wedge"]
