from __future__ import annotations

import math

import numpy as np
import pytest

from detservo.geometry.planar import compose
from detservo.servo.collision import base_clearance, min_clearance
from detservo.servo.robot import load_robot
from detservo.servo.targets import (
    MachineGeometry,
    Task,
    base_target,
    expected_position,
    gripper_target,
)

R = 0.225


def test_hand_computed_clearances():
    M = (1.0, 2.0, math.pi / 2)  # machine x axis along world +y
    # 0.5 m in front of the input face (machine +x = world +y): 0.5 - 0.175 - 0.225
    assert base_clearance((1.0, 2.5, 0.0), R, M) == pytest.approx(0.1)
    # off a corner: corner at machine (0.175, 0.35) -> world (1 - 0.35, 2 + 0.175)
    q = compose(M, (0.175 + 0.3, 0.35 + 0.4, 0.0))
    assert base_clearance(q, R, M) == pytest.approx(0.5 - R)
    # centre inside the machine: depth to the nearest side, minus the radius
    assert base_clearance(compose(M, (0.1, 0.0, 0.0)), R, M) == pytest.approx(-0.075 - R)
    assert min_clearance((1.0, 2.5, 0.0), R, [M, (5.0, 5.0, 0.0)]) == pytest.approx(0.1)


@pytest.mark.parametrize(
    "task",
    [
        "pick:M:output",
        "pick:M:input",
        "put:M:input",
        "put:M:slide",
        "pick:M:shelf-left",
        "pick:M:shelf-right",
    ],
)
def test_base_targets_clear_the_machine(task):
    robot = load_robot()
    M = (0.3, -1.0, 0.7)
    t = Task.parse(task)
    p, n = expected_position(t, M, MachineGeometry())
    b = base_target(gripper_target(p, t, n, robot.targets), n, robot.targets)
    assert base_clearance(b, robot.base.drive.radius, M) > 0.01
    # and every pose of the back-off, 0.1 m further out, is clearer still
    assert base_clearance(compose(b, (-0.1, 0.0, 0.0)), R, M) > base_clearance(b, R, M)
    assert np.isfinite(base_clearance(b, R, M))
