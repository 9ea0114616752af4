from __future__ import annotations

import math

import numpy as np
import pytest

from detservo.sim.navigation import NavConfig, NavigationStandIn


def test_duration_and_path_hand_computed():
    nav = NavigationStandIn(
        NavConfig(speed=0.5, yaw_rate=1.0, pos_sigma=0.0, yaw_sigma=0.0, settle_s=0.5)
    )
    run = nav.plan((0.0, 0.0, 3.0), (3.0, 4.0, -3.0))  # 5 m; turn wraps: 2 pi - 6 = 0.283 rad
    assert run.duration == pytest.approx(5.0 / 0.5 + 0.5)
    assert run.end == (3.0, 4.0, pytest.approx(-3.0))
    mid = run.pose_at(run.duration / 2)
    assert mid[:2] == pytest.approx((1.5, 2.0))
    assert abs(mid[2]) == pytest.approx(math.pi, abs=0.01)  # the short way round, through pi
    assert run.status_at(1.0) == "active" and run.status_at(run.duration) == "reached"


def test_arrival_scatter_is_seeded_and_of_the_stated_size():
    ends = []
    for seed in (1, 1, 2):
        ends.append(
            NavigationStandIn(NavConfig(pos_sigma=0.03), seed=seed).plan((0, 0, 0), (2, 0, 0)).end
        )
    assert ends[0] == ends[1] and ends[0] != ends[2]
    nav = NavigationStandIn(NavConfig(pos_sigma=0.03, yaw_sigma=0.02), seed=0)
    e = np.array([nav.plan((0, 0, 0), (1, 1, 0.5)).end for _ in range(2000)]) - [1, 1, 0.5]
    assert e[:, 0].std() == pytest.approx(0.03, rel=0.1) and e[:, 2].std() == pytest.approx(
        0.02, rel=0.1
    )


def test_failures():
    nav = NavigationStandIn(NavConfig(fail_prob=1.0), seed=0)
    run = nav.plan((0, 0, 0), (2, 0, 0))
    assert (
        run.failed
        and run.status_at(run.duration + 1) == "failed"
        and run.end[0] == pytest.approx(1.0)
    )
    with pytest.raises(ValueError):
        NavConfig(speed=0)
