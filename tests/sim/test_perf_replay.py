"""The replayed closed loop of ``detservo perf --group sim``: a seeded attempt repeats
itself, so every replayed frame meets the camera pose it was rendered at."""

from __future__ import annotations

import math

import pytest

from detservo.sim import perf as bench


def test_replayed_frames_meet_their_camera_poses():
    rate = bench._closed_loop_rate("oracle", True, 12, 1, replay=True)
    assert math.isfinite(rate) and rate > 0


def test_a_replay_that_leaves_the_recorded_run_is_refused(monkeypatch):
    from detservo.sim.simulation import Simulation

    start = Simulation.__init__

    def other_start(self, task, start_pose, *a, **kw):  # every run after the first moved 1 cm
        other_start.calls += 1
        if other_start.calls > 1:
            start_pose = (start_pose[0] + 0.01, start_pose[1], start_pose[2])
        start(self, task, start_pose, *a, **kw)

    other_start.calls = 0
    monkeypatch.setattr(Simulation, "__init__", other_start)
    with pytest.raises(RuntimeError, match="left the recorded one at cycle 0"):
        bench._closed_loop_rate("oracle", True, 12, 1, replay=True)
