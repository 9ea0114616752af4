"""The base drive model: ramps against hand-computed profiles, slip and odometry drift."""

from __future__ import annotations

import math

import numpy as np
import pytest

from detservo.servo.robot import load_robot
from detservo.sim.drive import DriveNoise, OmniBase, ramp_velocity

DRIVE = load_robot().base.drive


def test_acceleration_and_deceleration_follow_the_drive_limits():
    b = OmniBase(DRIVE, (0.0, 0.0, 0.0))
    b.command((0.3, 0.0, 0.0))
    b.advance(0.5)  # 0.4 m/s^2 for 0.5 s: v = 0.2, x = 0.4 * 0.5^2 / 2 = 0.05 (+ Euler: one cycle)
    assert b.v[0] == pytest.approx(0.2)
    assert b.pose[0] == pytest.approx(0.05 + 0.5 * 0.4 * 0.02 * 0.5, abs=1e-9)
    b.advance(1.0)
    assert b.v[0] == pytest.approx(0.3)
    b.command((0.0, 0.0, 0.0))
    b.advance(0.1)  # 1.5 m/s^2: 0.15 m/s lost
    assert b.v[0] == pytest.approx(0.15)
    b.advance(0.2)
    assert b.v[0] == 0.0
    r = OmniBase(DRIVE, (0.0, 0.0, 0.0))
    r.command((0.0, 0.0, -1.0))
    r.advance(0.25)
    assert r.v[2] == pytest.approx(-0.4)  # 1.6 rad/s^2
    r.command((0.0, 0.0, 1.0))
    r.advance(0.1)  # reversing: decelerate at 3.2 rad/s^2 first, 0.32 rad/s in 0.1 s
    assert r.v[2] == pytest.approx(-0.08)


def test_top_speed_caps_translation_and_nan_is_zero():
    v = np.zeros(3)
    for _ in range(500):
        v = ramp_velocity(v, np.array([1.0, 1.0, 0.0]), DRIVE, DRIVE.cycle_s)
    assert math.hypot(v[0], v[1]) == pytest.approx(DRIVE.top_speed)
    b = OmniBase(DRIVE, (1.0, 2.0, 0.5))
    b.command((np.nan, np.inf, 0.0))
    b.advance(1.0)
    assert b.pose == (1.0, 2.0, 0.5)


def test_without_noise_odometry_is_the_truth_and_a_circle_closes():
    b = OmniBase(DRIVE, (0.0, 0.0, 0.0))
    b.command((0.2, 0.0, 0.4))
    b.advance(30.0)
    assert np.allclose(b.odom_pose, b.true_pose)
    # steady state: a circle of radius v / omega = 0.5 m about (0, 0.5) (after the ramp)
    assert math.hypot(b.pose[0], b.pose[1] - 0.5) == pytest.approx(0.5, abs=0.02)


def test_slip_and_scale_make_odometry_drift_reproducibly():
    def drive(seed, slip):
        b = OmniBase(
            DRIVE, (0.0, 0.0, 0.0), DriveNoise(slip=slip, odom_scale=(0.01, 0.0, 0.0)), seed=seed
        )
        b.command((0.3, 0.1, 0.2))
        b.advance(10.0)
        return np.array(b.pose), np.array(b.odometry)

    p1, o1 = drive(3, 0.1)
    p2, o2 = drive(3, 0.1)
    assert np.array_equal(p1, p2) and np.array_equal(o1, o2)
    p3, _ = drive(4, 0.1)
    assert not np.allclose(p1, p3)
    drift = np.linalg.norm(p1[:2] - o1[:2])
    assert 0.005 < drift < 0.3
    p0, o0 = drive(3, 0.0)
    # scale error alone: odometry overestimates forward motion by 1 %
    assert 0.0 < np.linalg.norm(p0[:2] - o0[:2]) < 0.05
