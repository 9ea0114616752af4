"""The simulator's camera latency: each frame reaches the servo ``latency`` seconds after
its exposure, stamped with its exposure time, and the compensated servo still picks."""

from __future__ import annotations

import math

import pytest

from detservo.errors import DetservoError
from detservo.sim.bench import load_protocol
from detservo.sim.simulation import SimConfig, Simulation

DT = 0.066  # s, the shipped robot's control period


def _sim(latency: float, compensation: bool = True, t_max: float = 90.0, seed: int = 0):
    start = tuple(load_protocol("paper-100").starts[0])
    cfg = SimConfig(latency_s=latency, latency_compensation=compensation, t_max=t_max)
    return Simulation("pick:C-BS:output", start, cfg=cfg, seed=seed)


def _record_frame_times(sim) -> list[tuple[float, float | None]]:
    """Wrap the servo's step to record ``(t, frame_time)`` of every cycle."""
    seen = []
    step = sim.controller.step

    def spy(t, *a, frame_time=None, **kw):
        seen.append((t, frame_time))
        return step(t, *a, frame_time=frame_time, **kw)

    sim.controller.step = spy
    return seen


@pytest.mark.parametrize(
    ("latency", "phase"),
    # m = ceil(L / dt) cycles; exposed m dt - L after a cycle starts
    [(0.0, 0.0), (0.066, 0.0), (0.05, 0.016), (0.1, 0.032), (0.2, 0.064)],
)
def test_exposure_phase_by_hand(latency, phase):
    assert Simulation.exposure_phase(latency, DT) == pytest.approx(phase, abs=1e-12)


@pytest.mark.parametrize("latency", [0.0, 0.05, 0.1, 0.2])
def test_frames_reach_the_servo_latency_after_their_exposure(latency):
    sim = _sim(latency, t_max=3.0)
    seen = _record_frame_times(sim)
    sim.run()
    m = math.ceil(latency / DT - 1e-9)
    assert len(seen) > m + 10
    assert all(ft is None for _, ft in seen[:m])  # nothing has arrived yet
    for t, ft in seen[m:]:
        assert ft is not None and t - ft == pytest.approx(latency, abs=1e-9)


def test_pick_succeeds_with_100_ms_latency_compensated():
    # the analytic oracle's boxes are exact: the grasp is as good as without latency
    # (0.07 mm; uncompensated, 3 mm: the gripper's 0.03 m/s for 100 ms in FineTune)
    res = _sim(0.1).run()
    assert res.success, res.outcome
    assert res.grasp_error_m < 0.001


def test_negative_latency_is_refused():
    with pytest.raises(DetservoError, match="latency must be >= 0 s"):
        SimConfig(latency_s=-0.1)


def test_bench_cli_latency_options_reach_the_attempts(tmp_path):
    """--latency and --no-latency-compensation reach the simulated servo (the grasp error
    of one seeded attempt changes with compensation) and results.json names them."""
    import csv
    import json

    from typer.testing import CliRunner

    from detservo.cli import app

    errors = {}
    for flag in ("--latency-compensation", "--no-latency-compensation"):
        out = tmp_path / flag
        args = ["bench", "--model", "oracle", "--method", "vs", "--attempts", "1"]
        args += ["--workers", "1", "--latency", "0.1", flag, "--out", str(out)]
        r = CliRunner().invoke(app, args)
        assert r.exit_code == 0, r.output
        data = json.loads((out / "results.json").read_text())
        assert data["latency"] == {"seconds": 0.1, "compensation": flag == "--latency-compensation"}
        row = next(csv.DictReader((out / "attempts.csv").read_text().splitlines()))
        errors[flag] = float(row["grasp_error_mm"])
    assert errors["--latency-compensation"] < errors["--no-latency-compensation"]
