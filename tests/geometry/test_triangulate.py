"""Triangulation against analytic ground truth (no renderer needed).

The ground truth box of a cylinder is found by brute force here: its top and bottom
circles sampled every 0.05 degrees and projected with cv2.projectPoints (independent
of the tangent construction used by the error study and by the "exact" method).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from detservo.errors import DetservoError
from detservo.geometry.planar import compose
from detservo.geometry.triangulate import face_alpha, triangulate
from tests.studies import load_study

study = load_study("triangulation_study")

K = np.array([[618.43, 0.0, 312.16], [0.0, 618.43, 235.06], [0.0, 0.0, 1.0]])
WP_D, WP_H = 0.04, 0.025


def project(points):
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 1, 3)
    uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, None)
    return uv.reshape(-1, 2)


def brute_cylinder_box(bottom, d=WP_D, h=WP_H, n=7200):
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.stack(
        [bottom[0] + d / 2 * np.cos(phi), np.zeros(n), bottom[2] + d / 2 * np.sin(phi)], 1
    )
    pts = np.vstack([ring + np.array([0, bottom[1], 0]), ring + np.array([0, bottom[1] - h, 0])])
    uv = project(pts)
    return np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])


def face_corners(bottom, w, h, alpha):
    e = np.array([math.cos(alpha), 0.0, -math.sin(alpha)])
    up = np.array([0.0, -h, 0.0])
    b = np.asarray(bottom, float)
    return np.array([b - w / 2 * e, b + w / 2 * e, b - w / 2 * e + up, b + w / 2 * e + up])


def box_of(points):
    uv = project(points)
    return np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])


CYL_POSES = [
    (0.15, 0.0, 0.0355),
    (0.2, math.radians(20), 0.0355),
    (0.35, math.radians(-25), 0.0355),
    (0.6, math.radians(12), -0.005),  # support above the camera's optical axis
    (1.2, math.radians(-20), 0.10),
    (0.25, math.radians(5), 0.012),  # camera between bottom and top of the workpiece
]


@pytest.mark.parametrize("dist,bearing,drop", CYL_POSES)
def test_exact_cylinder_recovers_bottom_centre(dist, bearing, drop):
    truth = np.array([dist * math.sin(bearing), drop, dist * math.cos(bearing)])
    box = brute_cylinder_box(truth)
    p = triangulate(box, K, WP_D, WP_H, method="exact")
    assert np.linalg.norm(p - truth) < 2e-5
    p_bottom_only = triangulate(box, K, WP_D, None, method="exact", use_top_edge=False)
    assert np.linalg.norm(p_bottom_only - truth) < 2e-5


@pytest.mark.parametrize("dist,bearing,drop", CYL_POSES)
def test_paper_cylinder_is_close_and_beats_alpha_zero_off_axis(dist, bearing, drop):
    truth = np.array([dist * math.sin(bearing), drop, dist * math.cos(bearing)])
    box = brute_cylinder_box(truth)
    p = triangulate(box, K, WP_D, WP_H, method="paper")
    # the paper's segment model is an approximation: depth and lateral within 2 mm,
    # height off by about dy * r (the lower edge is the front of the bottom circle)
    assert abs(p[0] - truth[0]) < 2e-3 and abs(p[2] - truth[2]) < 2e-3
    depth = truth[2]
    assert abs(p[1] - truth[1]) < 1.1 * abs(drop) * (WP_D / 2) / (depth - WP_D / 2) + 1e-4
    if abs(bearing) > math.radians(10):
        p0 = triangulate(box, K, WP_D, WP_H, method="paper", alpha=0.0, shape="cylinder")
        assert np.linalg.norm(p0 - truth) > 3 * np.linalg.norm(p - truth)


@pytest.mark.parametrize("w,h", [(0.03, 0.02), (0.0585, 0.02)])
@pytest.mark.parametrize("yaw_deg", [-30, -10, 0, 15, 30])
def test_face_xz_exact_for_both_methods_and_sign_of_sin_term(w, h, yaw_deg):
    alpha = math.radians(yaw_deg)
    truth = np.array([0.05, 0.0355, 0.3])
    box = box_of(face_corners(truth, w, h, alpha))
    for method in ("paper", "exact"):
        p = triangulate(box, K, w, h, method=method, alpha=alpha)
        assert abs(p[0] - truth[0]) < 1e-9 and abs(p[2] - truth[2]) < 1e-9
    exact = triangulate(box, K, w, h, method="exact", alpha=alpha)
    assert np.linalg.norm(exact - truth) < 1e-9
    if yaw_deg != 0:
        # the printed sign (alpha the other way round) is wrong in detservo's frames
        flipped = triangulate(box, K, w, h, method="paper", alpha=-alpha)
        assert abs(flipped[2] - truth[2]) > 1e-3


def test_face_alpha_from_world_yaws_matches_geometry():
    """A face placed in the world, seen from a level camera on a robot: alpha from the
    planar yaws reproduces the face's orientation in the camera frame."""
    T_world_base = (1.0, 2.0, math.radians(100))
    T_world_face = compose(T_world_base, (0.4, -0.03, math.radians(-160)))  # facing the robot
    normal_in = T_world_face[2] + math.pi  # into the face: opposite its outward x axis
    alpha = face_alpha(T_world_base[2], normal_in)
    # face centre and edge direction (its y axis) in the base frame
    rel_yaw = T_world_face[2] - T_world_base[2]
    c_base = np.array([0.4, -0.03])
    e_base = np.array([-math.sin(rel_yaw), math.cos(rel_yaw)])
    # base (x fwd, y left) -> camera (x right = -y_base, z fwd = x_base), camera at base origin
    to_cam = lambda v: np.array([-v[1], 0.0, v[0]])  # noqa: E731
    w, h = 0.0585, 0.02
    centre = to_cam(c_base) + np.array([0, 0.03, 0])
    e = to_cam(e_base)
    up = np.array([0, -h, 0])
    corners = np.array(
        [centre - w / 2 * e, centre + w / 2 * e, centre - w / 2 * e + up, centre + w / 2 * e + up]
    )
    p = triangulate(box_of(corners), K, w, h, method="exact", alpha=alpha)
    assert np.linalg.norm(p - centre) < 1e-9


def test_study_silhouette_matches_brute_force():
    truth = np.array([0.07, 0.03, 0.4])
    a = study.ground_truth_box(study.OBJECTS[0], truth, 0.0, K)
    b = brute_cylinder_box(truth)
    assert np.abs(a - b).max() < 1e-3


def test_study_table_exact_is_exact_without_noise_and_paper_is_not():
    rows = study.run_study(draws=1, seed=0, noises=(0.0,))
    by = {(r["object"], r["method"]): r for r in rows}
    for obj in ("workpiece", "conveyor", "slide"):
        assert by[(obj, "exact")]["max_mm"] < 1e-3
        assert by[(obj, "paper")]["max_mm"] > 0.1
        assert by[(obj, "exact")]["poses"] > 50


@pytest.mark.parametrize(
    "box",
    [
        [np.nan, 10, 20, 30],
        [10, 10, 10, 30],  # no width
        [20, 10, 10, 30],
        [1, 2, 3],
        "abc",
        [0, 0, np.inf, 5],
    ],
)
def test_bad_boxes_raise_detservo_error(box):
    with pytest.raises(DetservoError):
        triangulate(box, K, WP_D, WP_H, method="exact")


def test_bad_inputs_raise_detservo_error():
    box = [300, 200, 340, 260]
    with pytest.raises(DetservoError):
        triangulate(box, np.eye(2), WP_D, WP_H)
    with pytest.raises(DetservoError):
        triangulate(box, K, -0.04, WP_H)
    with pytest.raises(DetservoError):
        triangulate(box, K, WP_D, None, method="exact")
    with pytest.raises(DetservoError):
        triangulate(box, K, WP_D, WP_H, method="icp")
    with pytest.raises(DetservoError):
        triangulate(box, K, WP_D, WP_H, alpha=float("nan"))


@pytest.mark.parametrize("yaw_deg", [-30, -12, 0, 20, 30])
@pytest.mark.parametrize("bearing_deg", [-20, 0, 15])
def test_exact_face_box_with_depth_recovers_bottom_centre(yaw_deg, bearing_deg):
    """The scene's labels are shallow boxes (0.03 m deep): their side shows at an angle.
    Ground truth: the 8 corners projected; the bottom-face centre is the answer."""
    alpha, b = math.radians(yaw_deg), math.radians(bearing_deg)
    w, h, d = 0.03, 0.02, 0.03
    front = np.array([0.3 * math.sin(b), 0.05, 0.3 * math.cos(b)])
    n = np.array([math.sin(alpha), 0.0, math.cos(alpha)])
    f = face_corners(front, w, h, alpha)
    corners = np.vstack([f, f + d * n])
    truth = front + d / 2 * n
    box = box_of(corners)
    p = triangulate(box, K, w, h, method="exact", alpha=alpha, depth=d, use_top_edge=False)
    assert np.linalg.norm(p - truth) < 1e-9
    paper = triangulate(box, K, w, h, method="paper", alpha=alpha, depth=d)
    if abs(yaw_deg - bearing_deg) >= 25:  # the side face shows: the flat-segment model misreads it
        assert np.linalg.norm(paper - truth) > 0.01


def test_against_rendered_ground_truth():
    """The renderer's label boxes (pixel-quantised, partly hidden by the machine's own
    parts) on a small grid: "exact" is within a few mm near the object, and clearly beats
    the paper's flat-segment model on the turned belt end."""
    for kind, bound in (("workpiece", 0.002), ("conveyor", 0.015)):
        obj, cases, _ = study.rendered_cases(
            kind, distances=(0.2, 0.3), bearings_deg=[-10, 10], yaws_deg=[-30, 30], drops=(0.0305,)
        )
        assert len(cases) == 4
        for truth, box, yaw, _d in cases:
            kw = {"alpha": yaw, "shape": obj.shape, "depth": obj.depth}
            exact = triangulate(
                box,
                K,
                obj.width,
                obj.height,
                method="exact",
                use_top_edge=obj.shape == "cylinder",
                **kw,
            )
            paper = triangulate(box, K, obj.width, obj.height, method="paper", **kw)
            assert np.linalg.norm(exact - truth) < bound
            if kind == "conveyor":
                assert np.linalg.norm(paper - truth) > 2 * np.linalg.norm(exact - truth) + 0.01
