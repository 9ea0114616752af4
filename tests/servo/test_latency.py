"""Latency: the pose history's SE(2) interpolation against hand-computed poses, and the
servo triangulating a late frame with the pose of its exposure (a base at constant
velocity, checked against the geometry of the motion)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from detservo.geometry.planar import wrap_angle
from detservo.servo.api import VisualServo
from detservo.servo.kinematics import T_odom_camera
from detservo.servo.pose_history import PoseHistory

from .servo_loop import cylinder_world, project_box

# ------------------------------------------------------------------ the pose history


def test_history_interpolates_linearly_in_x_y_yaw_and_the_gripper():
    h = PoseHistory(span_s=5.0)
    h.add(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    h.add(1.0, (1.0, 2.0, 0.5), (0.1, -0.02, 0.04))
    pose, g = h.at(0.25)
    # a quarter of the way: x 0.25, y 0.5, yaw 0.125; gripper a quarter of each axis
    assert pose == pytest.approx((0.25, 0.5, 0.125), abs=1e-12)
    np.testing.assert_allclose(g, [0.025, -0.005, 0.01], atol=1e-12)


def test_history_returns_an_entry_exactly_at_its_time():
    h = PoseHistory(span_s=5.0)
    h.add(0.0, (0.1, 0.2, 0.3), (0.01, 0.02, 0.03))
    h.add(0.066, (0.7, -0.2, -3.1), (0.04, 0.05, 0.06))
    h.add(0.132, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0))
    pose, g = h.at(0.066)
    assert pose == (0.7, -0.2, -3.1)
    assert g.tolist() == [0.04, 0.05, 0.06]


@pytest.mark.parametrize("yaw_a", [math.pi - 0.1, -math.pi + 0.1])
def test_history_yaw_turns_the_short_way_through_pi(yaw_a):
    # from pi - 0.1 to -pi + 0.1 is a turn of +0.2 rad through pi, not -6.08 rad through 0
    # (and back the other way); linear in the raw numbers would pass through yaw 0
    yaw_b = -yaw_a
    turn = 0.2 if yaw_a > 0 else -0.2
    h = PoseHistory(span_s=5.0)
    h.add(0.0, (0.0, 0.0, yaw_a), (0.0, 0.0, 0.0))
    h.add(1.0, (0.0, 0.0, yaw_b), (0.0, 0.0, 0.0))
    for s in (0.25, 0.5, 0.75):
        yaw = h.at(s)[0][2]
        assert abs(wrap_angle(yaw - (yaw_a + s * turn))) < 1e-12
        assert -math.pi <= yaw < math.pi
    assert math.cos(h.at(0.5)[0][2]) == pytest.approx(-1.0, abs=1e-12)  # yaw +-pi


def test_history_keeps_its_span_and_refuses_times_outside_it():
    h = PoseHistory(span_s=0.5)
    for k in range(11):  # t = 0, 0.1, ..., 1.0
        h.add(0.1 * k, (0.1 * k, 0.0, 0.0), (0.0, 0.0, 0.0))
    # the oldest entry kept is the newest one at or before t - span = 0.5
    assert h.oldest == pytest.approx(0.5) and h.newest == pytest.approx(1.0)
    assert h.at(0.55)[0][0] == pytest.approx(0.55)
    older = h.at(0.45)
    assert isinstance(older, str) and "older than the pose history" in older
    later = h.at(1.05)
    assert isinstance(later, str) and "after the newest pose" in later
    with pytest.raises(ValueError, match="before its newest"):
        h.add(0.9, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


# ------------------------------------------------------------------ the servo
# The machine at the origin, yaw 0: its output face looks along -x; the pick's workpiece
# stands near (-0.14, 0, 0.90). The base faces +x (yaw 0) from x = -0.84 (the camera is
# 0.69 m from the workpiece) and drives sideways along +y at V m/s, the gripper at home.
MACHINE = (0.0, 0.0, 0.0)
TRUTH = np.array([-0.14 - 0.006, 0.004, 0.90])
V = 0.3  # m/s, along odom +y
LATENCY = 0.100  # s, exposure to arrival
DT = 1 / 15  # s, control period
X_BASE, Y0 = -0.84, -0.12
TOL = 0.05e-3  # m, twice the triangulation error of this view's boxes (see below)


def base_at(t: float):
    return (X_BASE, Y0 + V * t, 0.0)


def drive_past(servo: VisualServo, latency: float = LATENCY, cycles: int = 12):
    """Step the servo along the constant-velocity drive; each frame's box is the workpiece
    projected from the camera of the exposure time ``t - latency``. Returns the outputs."""
    home = np.asarray(servo.robot.gripper.home, dtype=np.float64)
    points = cylinder_world(TRUTH)
    cam = servo.robot.camera
    outs = []
    for k in range(cycles):
        t = k * DT
        te = t - latency
        dets, frame_time = [], None
        if te >= 0.0:
            box = project_box(
                points, T_odom_camera(base_at(te), home, servo.robot), cam.K, (640, 480)
            )
            assert box is not None, "the workpiece left the image"
            dets, frame_time = [(box, 0, 0.9)], te
        outs.append(servo.step(t, base_at(t), home, detections=dets, frame_time=frame_time))
    return outs


def _servo(compensation: bool, **kw) -> VisualServo:
    sv = VisualServo(latency_compensation=compensation, **kw)
    sv.start("pick:C-BS:output", MACHINE, 0.0)
    return sv


def test_static_triangulation_error_of_this_view():
    # the tolerance TOL: the 360-point rings' box is the cylinder's to cos(pi/360), 4e-5
    # relative, so the depth from its width is right to 0.69 m * 4e-5 = 0.03 mm
    sv = VisualServo()
    sv.start("pick:C-BS:output", MACHINE, 0.0)
    outs = drive_past(sv, latency=0.0)
    assert all(o.measured for o in outs)
    assert np.linalg.norm(outs[-1].estimate - TRUTH) < TOL


def test_compensated_servo_sees_the_true_target_through_100_ms_latency():
    outs = drive_past(_servo(True))
    # cycles 0 and 1 (t < 0.1 s) have no frame yet; from cycle 2 on every frame is measured
    assert [o.measured for o in outs[:2]] == [False, False]
    assert all(o.measured and o.frame_skipped is None for o in outs[2:])
    # linear interpolation is exact for a base translating at constant velocity, so each
    # measurement is that of a frame seen without latency (within TOL, test above)
    assert np.linalg.norm(outs[-1].estimate - TRUTH) < TOL


def test_uncompensated_servo_is_off_by_the_distance_travelled_during_the_latency():
    outs = drive_past(_servo(False))
    assert all(o.measured for o in outs[2:])
    # it places the camera where the base is at arrival, V * latency = 0.03 m further
    # along +y than where the frame was exposed: every point it sees moves with it
    err = outs[-1].estimate - TRUTH
    np.testing.assert_allclose(err, [0.0, V * LATENCY, 0.0], atol=TOL)


def test_a_frame_older_than_the_pose_history_is_skipped_with_a_reason():
    sv = _servo(True, pose_history_s=0.3)
    drive_past(sv, latency=0.1, cycles=10)  # history now covers about [0.27, 0.6] s
    t = 10 * DT
    home = sv.robot.gripper.home
    cam = sv.robot.camera
    box = project_box(
        cylinder_world(TRUTH), T_odom_camera(base_at(t - 0.5), home, sv.robot), cam.K, (640, 480)
    )
    out = sv.step(t, base_at(t), home, detections=[(box, 0, 0.9)], frame_time=t - 0.5)
    assert not out.measured
    assert "older than the pose history" in out.frame_skipped
    ahead = sv.step(t + DT, base_at(t + DT), home, detections=[(box, 0, 0.9)], frame_time=t + 1)
    assert not ahead.measured and "after the cycle time" in ahead.frame_skipped
