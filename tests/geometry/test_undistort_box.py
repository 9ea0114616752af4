"""undistort_box: boxes from a distorted image back to the ideal pinhole image.

References: OpenCV's ``cv2.projectPoints`` (the distorted projection, independent of
detservo's model code) and the pinhole projection of the same 3D points."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from detservo.errors import DetservoError
from detservo.geometry.camera import Camera, undistort_box
from detservo.geometry.triangulate import triangulate

K = Camera().K
BARREL = (-0.3, 0.1, 0.0, 0.0, 0.0)
PINCUSHION = (0.15, 0.0, 0.0, 0.0, 0.0)
WEBCAM = (-0.1, 0.0, 0.002, -0.001, 0.0)


def box_of(points_cam, dist) -> np.ndarray:
    uv, _ = cv2.projectPoints(
        np.ascontiguousarray(points_cam, dtype=np.float64).reshape(-1, 1, 3),
        np.zeros(3),
        np.zeros(3),
        K,
        None if dist is None else np.asarray(dist, dtype=np.float64),
    )
    uv = uv.reshape(-1, 2)
    return np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])


def rectangle(x0, x1, y0, y1, z, n=400) -> np.ndarray:
    """The outline of a rectangle parallel to the image plane (optical frame, m)."""
    t = np.linspace(0.0, 1.0, n)
    xs, ys = x0 + (x1 - x0) * t, y0 + (y1 - y0) * t
    edges = [
        np.c_[np.full(n, x0), ys],
        np.c_[np.full(n, x1), ys],
        np.c_[xs, np.full(n, y0)],
        np.c_[xs, np.full(n, y1)],
    ]
    return np.c_[np.vstack(edges), np.full(4 * n, z)]


def upright_cylinder(bottom, d=0.04, h=0.025, n=360) -> np.ndarray:
    """A workpiece standing on a level support: its axis is the camera's -y axis."""
    phi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    ring = np.c_[0.5 * d * np.cos(phi), np.zeros(n), 0.5 * d * np.sin(phi)]
    return np.vstack([ring, ring - np.array([0.0, h, 0.0])]) + np.asarray(bottom)


def test_no_distortion_is_the_identity():
    box = np.array([100.0, 50.0, 200.0, 120.0])
    np.testing.assert_array_equal(undistort_box(box, K, (0.0,) * 5), box)


@pytest.mark.parametrize("dist", [BARREL, PINCUSHION, WEBCAM])
@pytest.mark.parametrize(
    "extent",
    [
        (-0.25, -0.19, -0.18, -0.15),  # in one quadrant: the box touches at corners
        (-0.24, -0.12, -0.06, 0.05),  # across the centre row: the side edges bow
        (-0.05, 0.15, 0.1, 0.16),  # across the centre column: top and bottom bow
        (-0.2, 0.2, -0.15, 0.12),  # around the centre
    ],
)
def test_straight_edges_come_back_exactly(dist, extent):
    """A rectangle facing the camera has straight edges in the ideal image: its
    undistorted box is its pinhole box (to the outline's sampling, 1/400 of a side),
    wherever the distorted box touches the bent outline."""
    pts = rectangle(*extent, 0.5)
    ideal = box_of(pts, None)
    distorted = box_of(pts, dist)
    assert np.abs(distorted - ideal).max() > 2.0  # the distortion matters here
    np.testing.assert_allclose(undistort_box(distorted, K, dist), ideal, atol=0.05)


def in_view(box) -> bool:
    return box[0] >= 0 and box[1] >= 0 and box[2] <= 639 and box[3] <= 479


@pytest.mark.parametrize("dist", [WEBCAM, BARREL, PINCUSHION])
def test_workpiece_triangulation_through_a_distorted_lens(dist):
    """200 workpieces over the view at 0.25-0.8 m, boxes from cv2.projectPoints through
    the lens: ``triangulate(..., dist=)`` recovers the bottom centre to hundredths of a
    millimetre; the undistorted box alone is off by tenths (the rings are curved), the
    raw box by millimetres."""
    rng = np.random.default_rng(0)
    with_dist, box_only, raw = [], [], []
    while len(with_dist) < 200:
        z = rng.uniform(0.25, 0.8)
        bottom = np.array([rng.uniform(-0.35, 0.35) * z, rng.uniform(-0.2, 0.3) * z, z])
        box = box_of(upright_cylinder(bottom), dist)
        if not in_view(box):
            continue
        kw = {"method": "exact", "shape": "cylinder"}
        for p, errors in (
            (triangulate(box, K, 0.04, 0.025, dist=dist, **kw), with_dist),
            (triangulate(undistort_box(box, K, dist), K, 0.04, 0.025, **kw), box_only),
            (triangulate(box, K, 0.04, 0.025, **kw), raw),
        ):
            errors.append(np.linalg.norm(p - bottom) * 1000.0)
    # what this test measures (mm, median / 95th percentile), webcam lens: 0.008 / 0.029,
    # box only 0.20 / 2.0, raw 3.8 / 16.9; the strong barrel lens: 0.010 / 0.063,
    # 0.61 / 5.0, 12.1 / 50.5; the bounds below leave a margin
    assert np.median(with_dist) < 0.03 and np.percentile(with_dist, 95) < 0.15
    assert np.median(box_only) > 5 * np.median(with_dist)
    assert np.percentile(raw, 95) > 10.0


def test_face_triangulation_through_a_distorted_lens():
    """Belt-end-like label boxes (3 x 2 cm face, 3 cm deep, turned up to 0.6 rad): the
    face's box corners are points, so the correction makes the result exact."""
    from detservo.geometry.triangulate import _outline

    rng = np.random.default_rng(1)
    n, worst, worst_raw = 0, 0.0, 0.0
    while n < 200:
        z = rng.uniform(0.25, 0.8)
        centre = np.array([rng.uniform(-0.35, 0.35) * z, rng.uniform(-0.2, 0.3) * z, z])
        alpha = rng.uniform(-0.6, 0.6)
        box = box_of(_outline(centre, 0.03, 0.02, alpha, "face", 0.03), BARREL)
        if not in_view(box):
            continue
        n += 1
        kw = {"method": "exact", "alpha": alpha, "shape": "face", "depth": 0.03}
        p = triangulate(box, K, 0.03, 0.02, dist=BARREL, use_top_edge=False, **kw)
        p_raw = triangulate(box, K, 0.03, 0.02, use_top_edge=False, **kw)
        worst = max(worst, float(np.linalg.norm(p - centre)))
        worst_raw = max(worst_raw, float(np.linalg.norm(p_raw - centre)))
    assert worst < 1e-5 and worst_raw > 0.02


def test_dist_of_the_wrong_length_is_refused():
    with pytest.raises(DetservoError, match="5 values"):
        triangulate([100, 100, 140, 130], K, 0.04, 0.025, dist=(0.1, 0.0))
