"""Tasks and target poses, checked against hand-computed geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from detservo.errors import DetservoError
from detservo.geometry.planar import relative
from detservo.servo.robot import load_robot
from detservo.servo.targets import (
    MachineGeometry,
    Task,
    base_target,
    expected_position,
    gripper_target,
    search_pose,
)

OFF = load_robot().targets
GEO = MachineGeometry()


def test_task_parse_and_errors():
    t = Task.parse("pick:C-BS:output")
    assert (t.action, t.machine, t.place, t.target_kind) == ("pick", "C-BS", "output", "workpiece")
    assert Task.parse("put:C-RS1:slide").target_kind == "slide"
    assert Task.parse("put:C-CS1:input").target_kind == "conveyor"
    assert str(Task.parse("pick:C-CS1:shelf-left")) == "pick:C-CS1:shelf-left"
    for bad in (
        "pick:C-BS",
        "grab:C-BS:output",
        "pick:C-BS:roof",
        "put:C-CS1:shelf-left",
        "pick:C-RS1:slide",
        "::",
    ):
        with pytest.raises(DetservoError):
            Task.parse(bad)


def test_expected_positions_for_rotated_machine():
    M = (-2.518, 3.518, -2.356)  # C-CS1 in the paper's layout
    c, s = math.cos(M[2]), math.sin(M[2])
    p_out, n_out = expected_position(Task.parse("pick:C-CS1:output"), M, GEO)
    assert np.allclose(p_out, [M[0] - 0.14 * c, M[1] - 0.14 * s, 0.90])  # workpiece inset 0.035
    assert n_out == pytest.approx(M[2])
    p_in, n_in = expected_position(Task.parse("put:C-CS1:input"), M, GEO)
    assert np.allclose(p_in[:2], [M[0] + 0.175 * c, M[1] + 0.175 * s])
    assert math.cos(n_in - (M[2] + math.pi)) == pytest.approx(1.0)
    p_left, _ = expected_position(Task.parse("pick:C-CS1:shelf-left"), M, GEO)
    # machine -y is on the left of a robot facing the input face
    lateral = np.array([-s, c])
    assert np.dot(p_left[:2] - p_in[:2], lateral) == pytest.approx(-0.30)
    assert p_left[2] == pytest.approx(0.89)


def test_gripper_and_base_targets():
    M = (1.0, 2.0, math.pi / 2)
    task = Task.parse("pick:C-BS:output")
    p, n = expected_position(task, M, GEO)
    g = gripper_target(p, task, n, OFF)
    assert np.allclose(g, p + np.array([0, 0, 0.035]))
    b = base_target(g, n, OFF)
    # the gripper target seen from the base target: straight ahead, 0.28 m
    rel = relative(b, (g[0], g[1], 0.0))
    assert rel[0] == pytest.approx(0.28) and rel[1] == pytest.approx(0.0, abs=1e-12)
    # facing the face: the machine centre is ahead of the base target
    rel_m = relative(b, M)
    assert rel_m[0] > 0.28 and abs(rel_m[1]) < 1e-9
    put = Task.parse("put:C-BS:input")
    p2, n2 = expected_position(put, M, GEO)
    g2 = gripper_target(p2, put, n2, OFF)
    assert g2[2] == pytest.approx(p2[2] + 0.05)
    # puts shift 0.02 m into the machine: towards its centre
    assert np.linalg.norm(g2[:2] - M[:2]) == pytest.approx(0.175 - 0.02)
    slide = Task.parse("put:C-RS1:slide")
    p3, n3 = expected_position(slide, M, GEO)
    assert gripper_target(p3, slide, n3, OFF)[2] == pytest.approx(0.91 + 0.0275)


def test_search_pose_faces_the_interface_at_search_distance():
    M = (-4.525, 2.5, -1.571)
    for place, action, x in (
        ("input", "put", 0.175),
        ("output", "pick", 0.14),
        ("slide", "put", 0.26),
    ):
        task = Task(action, "C-RS1", place)
        s = search_pose(task, M, GEO, OFF)
        p, n = expected_position(task, M, GEO)
        rel = relative(s, (p[0], p[1], 0.0))
        assert rel[0] == pytest.approx(0.665 - x) and rel[1] == pytest.approx(0.0, abs=1e-9)
        assert math.cos(s[2] - n) == pytest.approx(1.0)
