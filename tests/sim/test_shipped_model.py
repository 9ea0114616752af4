"""The shipped models (the fast tier ``export/ssdlite-rcll.onnx``, the accurate tier
``export/fcos-rcll.onnx``, each with its card) on the robot side alone: the card's
contract loads, and on rendered camera frames each drives one closed-loop pick to Done.
Needs no torch."""

from __future__ import annotations

from pathlib import Path

import pytest

from detservo.servo.detector import Detector
from detservo.sim.attempt import run_sim

EXPORT = Path(__file__).resolve().parents[2] / "export"
SHIPPED = pytest.mark.parametrize(
    "model", [EXPORT / "ssdlite-rcll.onnx", EXPORT / "fcos-rcll.onnx"], ids=lambda p: p.stem
)


@SHIPPED
def test_shipped_card_names_the_rcll_classes_with_their_sizes(model):
    det = Detector(model, threads=1)
    sizes = {c.name: (c.width, c.height) for c in det.classes}
    assert sizes["workpiece"] == (0.04, 0.025)
    assert set(sizes) == {"workpiece", "conveyor", "slide"}


@pytest.mark.slow
@SHIPPED
def test_shipped_model_drives_a_pick_to_done(model, tmp_path):
    res, _ = run_sim(str(model), "pick:C-BS:output", start=3, out=tmp_path)
    states = [t["to"] for t in res.transitions]
    assert res.success, res.transitions
    assert states[-1] == "Done" and "FineTuneGripper" in states
