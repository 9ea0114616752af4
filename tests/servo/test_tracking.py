"""Tracking filter: weights, gate, misses, bad boxes (measurements from the test oracle)."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from detservo.errors import DetservoError
from detservo.servo.kinematics import T_odom_camera
from detservo.servo.robot import load_robot
from detservo.servo.tracking import Detection, MovingAverage, ObjectTracker, geometric_median

from .servo_loop import cylinder_world, face_world, project_box

ROBOT = load_robot()
K = ROBOT.camera.K
POSE = (0.0, 0.0, 0.0)
GRIP = (0.05, 0.0, 0.03)
T = T_odom_camera(POSE, GRIP, ROBOT)


def box_for(bottom):
    return project_box(cylinder_world(bottom), T, K, (640, 480))


def test_moving_average_hand_computed():
    f = MovingAverage((0.4, 0.3, 0.15, 0.1, 0.05))
    f.seed([0.0, 0.0, 0.0])
    f.push([1.0, 0.0, 0.0])
    assert f.value[0] == pytest.approx(0.4)
    f.push([2.0, 0.0, 0.0])
    assert f.value[0] == pytest.approx(0.4 * 2 + 0.3 * 1)
    g = MovingAverage((0.5, 0.25))
    g.push([4.0, 0, 0])
    assert g.value[0] == pytest.approx(4.0)  # renormalised over the entries present
    g.push([0.0, 0, 0])
    assert g.value[0] == pytest.approx(0.25 * 4 / 0.75)


def make_tracker(on_miss="skip", method="exact"):
    cfg = dataclasses.replace(ROBOT.tracking, on_miss=on_miss, method=method)
    return ObjectTracker(cfg, K, 0, 0.04, 0.025)


def test_measurement_in_odom_matches_ground_truth():
    truth = np.array([0.45, 0.02, 0.895])
    tr = make_tracker()
    tr.start(truth + np.array([0.05, -0.03, 0.0]))
    upd = tr.update([(box_for(truth), 0, 0.9)], T)
    assert upd.accepted and np.linalg.norm(upd.measurement - truth) < 1e-4
    for _ in range(5):
        upd = tr.update([(box_for(truth), 0, 0.9)], T)
    assert np.linalg.norm(upd.estimate - truth) < 1e-4  # history fully replaced


def test_geometric_median_hand_cases():
    line = np.array([[0.0, 0, 0], [1.0, 0, 0], [5.0, 0, 0]])
    assert geometric_median(line) == pytest.approx([1.0, 0, 0])  # the middle point
    square = np.array([[0.0, 0, 0], [1.0, 0, 0], [0.0, 1, 0], [1.0, 1, 0]])
    assert geometric_median(square) == pytest.approx([0.5, 0.5, 0], abs=1e-6)
    # the Fermat point of a triangle with all angles under 120 degrees: 120 degrees apart
    tri = np.array([[0.0, 0, 0], [4.0, 0, 0], [1.0, 3, 0]])
    q = geometric_median(tri)
    u = (tri - q) / np.linalg.norm(tri - q, axis=1)[:, None]
    for i, j in ((0, 1), (1, 2), (0, 2)):
        assert u[i] @ u[j] == pytest.approx(-0.5, abs=1e-6)
    # invariant under rotation and translation, unlike the coordinate-wise median
    R = cv2.Rodrigues(np.array([0.3, -0.5, 0.9]))[0]
    pts = np.random.default_rng(0).normal(size=(9, 3))
    assert geometric_median(pts @ R.T + 2.0) == pytest.approx(geometric_median(pts) @ R.T + 2.0)


def test_standing_median_replaces_the_moving_average_while_the_base_stands():
    rng = np.random.default_rng(3)
    base = np.array([0.45, 0.02, 0.895])
    pts = [base + rng.normal(0.0, 0.004, 3) * (1, 1, 0) for _ in range(12)]
    pts[8] = base + np.array([0.05, 0.0, 0.0])  # one far-off frame
    measured = []
    cfg = dataclasses.replace(ROBOT.tracking, median_while_standing=True)
    tr = ObjectTracker(cfg, K, 0, 0.04, 0.025)
    tr.start(base)
    for p in pts[:3]:  # moving
        measured.append(tr.update([(box_for(p), 0, 0.9)], T).measurement)
    w = np.asarray(cfg.weights)
    n = len(w)
    for k, p in enumerate(pts[3:]):  # standing: 9 frames
        upd = tr.update([(box_for(p), 0, 0.9)], T, standing=True)
        measured.append(upd.measurement)
        since = np.array(measured[3:])
        if k + 1 < n:  # too few yet: the moving average over the newest n, as while moving
            last = np.array((measured[::-1] + [base] * n)[:n])  # seeded with the expected
            assert np.allclose(upd.estimate, (w[:, None] * last).sum(0) / w.sum())
        else:  # the geometric median of every measurement since the base stopped
            assert np.allclose(upd.estimate, geometric_median(since))
    assert np.linalg.norm(upd.estimate - base) < 0.004  # the far-off frame does not pull it
    assert np.linalg.norm(since.mean(axis=0) - base) > 0.005  # where the mean would go
    assert tr.update([], T, standing=True).estimate == pytest.approx(geometric_median(since))
    # the base moves again: back to the moving average of the newest measurements
    upd = tr.update([(box_for(base), 0, 0.9)], T)
    last = np.array([upd.measurement, *measured[::-1][: n - 1]])
    assert np.allclose(upd.estimate, (w[:, None] * last).sum(0) / w.sum())
    # off (the paper): standing changes nothing
    tr0 = ObjectTracker(dataclasses.replace(cfg, median_while_standing=False), K, 0, 0.04, 0.025)
    tr0.start(base)
    for p in pts:
        upd = tr0.update([(box_for(p), 0, 0.9)], T, standing=True)
    last = np.array([tr0.measure(Detection(tuple(box_for(p)), 0), T) for p in pts[::-1][:n]])
    assert np.allclose(upd.estimate, (w[:, None] * last).sum(0) / w.sum())


def test_nearest_in_gate_is_taken_and_far_ones_rejected():
    truth = np.array([0.45, 0.02, 0.895])
    decoy = truth + np.array([0.0, 0.06, 0.0])
    tr = make_tracker()
    tr.start(truth + np.array([0.01, 0.0, 0.0]))
    upd = tr.update(
        [(box_for(decoy), 0, 0.9), (box_for(truth), 0, 0.9), (box_for(truth), 1, 0.9)], T
    )
    assert upd.accepted and np.linalg.norm(upd.measurement - truth) < 1e-4 and upd.candidates == 2
    # a gate of 0.4 m: a measurement 0.5 m from the estimate is refused
    tr3 = make_tracker()
    tr3.start(truth + np.array([0.0, 0.0, 0.5]))
    upd = tr3.update([(box_for(truth), 0, 0.9)], T)
    assert not upd.accepted and "gate" in upd.reason and upd.missed_in_row == 1


def test_bad_boxes_are_counted_not_used_and_misses_counted():
    truth = np.array([0.45, 0.02, 0.895])
    tr = make_tracker(on_miss="expected")
    expected = truth + np.array([0.02, 0.0, 0.0])
    tr.start(expected)
    bad = [
        ([np.nan, 1, 2, 3], 0, 0.9),
        ([10, 10, 5, 20], 0, 0.9),
        ("junk",),
        ([0, 0, 1, 1], 0, float("nan")),
    ]
    upd = tr.update(bad, T)
    assert not upd.accepted and upd.rejected == 3 and upd.missed_in_row == 1
    upd = tr.update([], T)
    assert upd.missed_in_row == 2 and np.allclose(upd.estimate, expected)
    tr.update([(box_for(truth), 0, 0.9)], T)
    upd = tr.update([], T)  # "expected": the miss feeds the expected position
    assert upd.estimate[0] == pytest.approx(0.3 * truth[0] + 0.7 * expected[0], abs=1e-4)
    skip = make_tracker(on_miss="skip")
    skip.start(expected)
    skip.update([(box_for(truth), 0, 0.9)], T)
    before = skip.estimate.copy()
    skip.update([], T)
    assert np.allclose(skip.estimate, before)


def test_face_tracking_uses_machine_relative_yaw():
    """A conveyor face turned 20 degrees relative to the camera: the face model with the
    relative yaw recovers its lower-edge centre; tracker shapes follow the normal yaw."""
    normal_yaw = math.radians(20.0)  # into the face, odom frame (camera looks along +x)
    lateral = normal_yaw + math.pi / 2
    centre = np.array([0.40, 0.03, 0.895])
    box = project_box(face_world(centre, lateral, 0.03, 0.02), T, K, (640, 480))
    tr = ObjectTracker(ROBOT.tracking, K, 1, 0.03, 0.02, face_normal_yaw=normal_yaw)
    tr.start(centre + np.array([0.02, 0.0, 0.0]))
    upd = tr.update([(box, 1, 0.9)], T)
    assert upd.accepted and np.linalg.norm(upd.measurement - centre) < 1e-6


def test_start_checks_expected_position():
    tr = make_tracker()
    with pytest.raises(DetservoError):
        tr.start([np.nan, 0, 0])
    with pytest.raises(DetservoError):
        _ = tr.estimate


def test_gate_on_expected_cannot_be_locked_out_by_wild_measurements():
    truth = np.array([0.45, 0.02, 0.895])
    wild1, wild2 = truth + np.array([0.12, 0.0, 0.0]), truth + np.array([0.24, 0.0, 0.0])
    results = {}
    for gate_on in ("expected", "estimate"):
        cfg = dataclasses.replace(ROBOT.tracking, gate_on=gate_on, gate_m=0.15)
        tr = ObjectTracker(cfg, K, 0, 0.04, 0.025)
        tr.start(truth)
        for p in [wild1] * 5 + [wild2] * 5:  # a drifting run of bad measurements
            tr.update([(box_for(p), 0, 0.9)], T)
        results[gate_on] = tr.update([(box_for(truth), 0, 0.9)], T).accepted
    assert results == {"expected": True, "estimate": False}


def test_lens_distortion_is_undone_before_triangulating():
    """A workpiece near the image corner seen through a barrel-distorting lens (box from
    cv2.projectPoints with the distortion): the tracker given the camera's ``dist``
    recovers the bottom centre; one that assumes a pinhole image is centimetres off."""
    dist = (-0.25, 0.08, 0.0, 0.0, 0.0)
    truth = np.array([0.42, 0.21, 0.84])  # left of and below the optical axis
    T_cam_odom = np.linalg.inv(T)
    P = (T_cam_odom @ np.c_[cylinder_world(truth), np.ones(720)].T).T[:, :3]
    uv, _ = cv2.projectPoints(P.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, np.array(dist))
    uv = uv.reshape(-1, 2)
    box = (uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max())
    assert box[0] < 120 and box[3] > 360  # far from the centre, where the lens bends most
    cfg = dataclasses.replace(ROBOT.tracking, method="exact")
    errors = {}
    for name, d in (("with dist", dist), ("pinhole", (0.0,) * 5)):
        tr = ObjectTracker(cfg, K, 0, 0.04, 0.025, dist=d)
        tr.start(truth)
        errors[name] = np.linalg.norm(tr.measure(Detection(box, 0, 0.9), T) - truth)
    assert errors["with dist"] < 2e-4, errors  # measured 0.03 mm
    assert errors["pinhole"] > 0.02, errors
