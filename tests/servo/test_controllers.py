"""Base P law (hand-computed cases, limits property) and the stepper ramp (against the
analytic trapezoidal profile and the paper's recursion)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from detservo.servo.controllers import (
    GripperAxes,
    StepperAxis,
    base_axis_speed,
    base_velocity,
    clamp_base_velocity,
    ramp_speed_next,
    record_move,
)
from detservo.servo.robot import BaseAxisConfig, load_robot

ROBOT = load_robot()
BASE = ROBOT.base
GRIP = ROBOT.gripper


def test_gains_from_config_match_reference_doc():
    assert BASE.x.gain == pytest.approx(2.0)
    assert BASE.yaw.gain == pytest.approx(1.4 / 0.75)


def test_base_axis_hand_computed_cases():
    ax = BASE.x  # v_max 0.35, v_min 0.006, a 0.9, gain 2.0, tol 0.01
    assert base_axis_speed(0.009, 5.0, ax) == 0.0  # inside tolerance
    assert base_axis_speed(1.0, 0.1, ax) == pytest.approx(0.09)  # ramp a*t
    assert base_axis_speed(1.0, 5.0, ax) == pytest.approx(0.35)  # v_max
    assert base_axis_speed(-0.05, 5.0, ax) == pytest.approx(-0.10)  # P: 0.05 * 2.0
    assert base_axis_speed(0.02, 0.0, ax) == pytest.approx(0.006)  # v_min at t = 0
    slow = BaseAxisConfig(
        v_max=0.35, v_min=0.03, accel=0.9, decel_distance=0.035, decel_factor=5.0, tolerance=0.01
    )
    assert base_axis_speed(0.011, 5.0, slow) == pytest.approx(0.03)  # v_min beats 0.022


def test_base_velocity_never_exceeds_limits_whatever_the_input():
    rng = np.random.default_rng(0)
    lim = np.array([BASE.x.v_max, BASE.y.v_max, BASE.yaw.v_max])
    specials = [np.nan, np.inf, -np.inf, 0.0, 1e300, -1e300]
    for _ in range(3000):
        e = rng.normal(0, rng.choice([0.001, 0.1, 10.0, 1e6]), 3)
        for k in range(3):
            if rng.random() < 0.15:
                e[k] = rng.choice(specials)
        t = rng.choice([rng.uniform(-5, 50), np.nan, np.inf])
        v = clamp_base_velocity(base_velocity(e, t, BASE), BASE)
        assert np.all(np.isfinite(v)) and np.all(np.abs(v) <= lim + 1e-12)
        raw = base_velocity(e, t, BASE)
        assert np.all(np.isfinite(raw)) and np.all(np.abs(raw) <= lim + 1e-12)
    assert np.all(base_velocity([1.0, 2.0], 1.0, BASE) == 0)  # wrong shape: stand still
    assert np.all(clamp_base_velocity([np.nan, 9.0, -9.0], BASE) == [0.0, 0.35, -1.4])


def trapezoid_time(steps, v_max, a):
    """Ideal constant-acceleration move time (s)."""
    if steps * a <= v_max**2:  # triangular: accelerate half the way
        return 2.0 * math.sqrt(steps / a)
    return steps / v_max + v_max / a


@pytest.mark.parametrize(
    "axis_name,dist", [("x", 0.1), ("x", 0.005), ("y", 0.03), ("z", 0.05), ("z", 0.0015)]
)
def test_stepper_move_matches_trapezoid_and_limits(axis_name, dist):
    cfg = getattr(GRIP, axis_name)
    start = cfg.travel_min if axis_name != "y" else -0.015
    ax = StepperAxis(cfg, GRIP.max_speed_steps, GRIP.accel_steps, start)
    prof = record_move(ax, start + dist)
    steps = round(dist * cfg.steps_per_m)
    assert ax.pos == round((start + dist) * cfg.steps_per_m) and not ax.moving
    assert len(prof.times) == steps  # no overshoot, no extra steps
    assert np.abs(prof.speeds).max() <= GRIP.max_speed_steps + 1e-9
    ideal = trapezoid_time(steps, GRIP.max_speed_steps, GRIP.accel_steps)
    # Austin's approximate intervals: within 5 % of the ideal time
    assert prof.times[-1] == pytest.approx(ideal, rel=0.05)
    # acceleration between steps stays near a, except the first and last few steps,
    # where Austin's recurrence (c_n for small |n|) is known to be coarse
    dv = np.diff(np.abs(prof.speeds[:-1]))
    dt = np.diff(prof.times[:-1])
    acc = np.abs(dv / dt)[3:-3]
    assert acc.size == 0 or acc.max() < 1.25 * GRIP.accel_steps


def test_stepper_parity_with_paper_recursion():
    """The paper's v_p / (a / v) recursion and Austin's intervals give the same move."""
    cfg = GRIP.x
    steps = 6000
    ax = StepperAxis(cfg, GRIP.max_speed_steps, GRIP.accel_steps, 0.0)
    prof = record_move(ax, steps / cfg.steps_per_m)
    v = 1.0 / (0.676 * math.sqrt(2.0 / GRIP.accel_steps))
    t, left = 1.0 / v, steps - 1
    while left > 0:
        v = max(ramp_speed_next(v, left, GRIP.max_speed_steps, GRIP.accel_steps), 50.0)
        t += 1.0 / v
        left -= 1
    assert prof.times[-1] == pytest.approx(t, rel=0.02)


def test_stepper_retarget_while_moving_reverses_smoothly():
    cfg = GRIP.x
    ax = StepperAxis(cfg, GRIP.max_speed_steps, GRIP.accel_steps, 0.0)
    prof = record_move(ax, 0.1, retarget=(1.0, 0.02))
    assert ax.position_m == pytest.approx(0.02, abs=1 / cfg.steps_per_m)
    moving = prof.speeds[prof.speeds != 0]
    sign_change = np.nonzero(np.diff(np.sign(moving)) != 0)[0]
    assert sign_change.size == 1
    # speed passes through (near) zero at the reversal: no jump from full speed
    i = sign_change[0]
    assert abs(moving[i]) < 300 and abs(moving[i + 1]) < 300
    # the overshoot past the reversal point is the stopping distance v^2 / (2a)
    v_at = np.abs(prof.speeds[prof.times <= 1.0]).max()
    peak = prof.positions.max()
    at_retarget = prof.positions[prof.times <= 1.0][-1]
    assert peak - at_retarget <= v_at**2 / (2 * GRIP.accel_steps) + 3


def test_stepper_clamps_to_travel_and_ignores_nan():
    ax = StepperAxis(GRIP.z, GRIP.max_speed_steps, GRIP.accel_steps, 0.0)
    record_move(ax, 1.0)
    assert ax.position_m == pytest.approx(GRIP.z.travel_max, abs=1e-5)
    ax.set_target(float("nan"))
    assert not ax.moving
    g = GripperAxes(GRIP)
    assert np.allclose(g.position, GRIP.home, atol=1e-5)
    g.set_target([-1.0, 1.0, 0.01], 0.0)
    g.advance(30.0)
    assert np.allclose(g.position, [GRIP.x.travel_min, GRIP.y.travel_max, 0.01], atol=1e-5)
