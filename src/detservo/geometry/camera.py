"""The camera model: pinhole intrinsics, optional Brown-Conrady distortion, a pose.

Projection of a world point ``p_w`` (metres) into pixels (OpenCV convention, pixel
centres at integer coordinates, u right, v down):

    p_c = R_c_w p_w + t_c_w                      (T_camera_world = T_world_camera^-1)
    x = X/Z, y = Y/Z                             (normalised image plane, Z > 0)
    r^2 = x^2 + y^2
    x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)
    y_d = y (1 + k1 r^2 + k2 r^4 + k3 r^6) + p1 (r^2 + 2 y^2) + 2 p2 x y
    u = fx x_d + cx,  v = fy y_d + cy

``dist = [k1, k2, p1, p2, k3]``, OpenCV's order, so ``cv2.projectPoints`` with
:attr:`Camera.K` and :attr:`Camera.dist` gives the same pixels. Back-projection
inverts the distortion iteratively (``cv2.undistortPoints``) and scales the
normalised ray by the depth Z. The default is the paper-era colour camera
(640 x 480, fx = fy = 618.4, cx = 312.2, cy = 235.1, no distortion).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import cv2
import numpy as np

from detservo.errors import DetservoError
from detservo.geometry.transforms import invert, is_rigid, transform_points

PAPER_INTRINSICS = (618.43, 618.43, 312.16, 235.06)
"""(fx, fy, cx, cy) of the paper-era camera at 640 x 480 (the robot's calibration, px)."""


@dataclass(frozen=True)
class Camera:
    """A pinhole camera with optional distortion and a pose ``T_world_camera``.

    ``fx, fy, cx, cy`` in pixels; ``dist`` = (k1, k2, p1, p2, k3) (dimensionless);
    ``T_world_camera`` maps optical-frame coordinates (x right, y down, z forward)
    to world coordinates (x forward, y left, z up).
    """

    width: int = 640
    height: int = 480
    fx: float = PAPER_INTRINSICS[0]
    fy: float = PAPER_INTRINSICS[1]
    cx: float = PAPER_INTRINSICS[2]
    cy: float = PAPER_INTRINSICS[3]
    dist: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    T_world_camera: np.ndarray = field(default_factory=lambda: np.eye(4))

    def __post_init__(self):
        if self.width <= 0 or self.height <= 0:
            raise DetservoError(f"camera size must be positive, got {self.width} x {self.height}")
        if not (self.fx > 0 and self.fy > 0):
            raise DetservoError(f"focal lengths must be > 0, got fx={self.fx}, fy={self.fy}")
        if len(self.dist) != 5:
            raise DetservoError(f"dist needs 5 values [k1, k2, p1, p2, k3], got {len(self.dist)}")
        T = np.asarray(self.T_world_camera, dtype=float)
        if not is_rigid(T):
            raise DetservoError("T_world_camera is not a rigid 4x4 transform")
        object.__setattr__(self, "T_world_camera", T)
        object.__setattr__(self, "dist", tuple(float(d) for d in self.dist))

    # --- intrinsics -------------------------------------------------------------------
    @property
    def K(self) -> np.ndarray:
        """The 3x3 intrinsic matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def has_distortion(self) -> bool:
        return is_distorted(self.dist)

    @property
    def T_camera_world(self) -> np.ndarray:
        return invert(self.T_world_camera)

    @property
    def position(self) -> np.ndarray:
        """The optical centre in world coordinates (m)."""
        return self.T_world_camera[:3, 3].copy()

    def with_pose(self, T_world_camera: np.ndarray) -> Camera:
        return replace(self, T_world_camera=np.asarray(T_world_camera, dtype=float))

    def without_distortion(self) -> Camera:
        return replace(self, dist=(0.0, 0.0, 0.0, 0.0, 0.0))

    # --- projection -------------------------------------------------------------------
    def to_camera(self, points_world) -> np.ndarray:
        """(N, 3) world points -> (N, 3) optical-frame points (m)."""
        return transform_points(self.T_camera_world, points_world)

    def project_camera_points(self, points_cam) -> np.ndarray:
        """(N, 3) optical-frame points with Z > 0 -> (N, 2) pixels (module equations)."""
        return project_points(points_cam, self.K, self.dist)

    def project(self, points_world) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) world points -> ((N, 2) pixels, (N,) depth Z in metres).

        Points with Z <= 0 (behind the camera) get NaN pixels.
        """
        P = self.to_camera(points_world)
        z = P[:, 2]
        uv = np.full((len(P), 2), np.nan)
        front = z > 0
        if front.any():
            uv[front] = self.project_camera_points(P[front])
        return uv, z

    def undistort_pixels(self, uv) -> np.ndarray:
        """(N, 2) pixels -> (N, 2) normalised coordinates (x, y) = (X/Z, Y/Z)."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        if not self.has_distortion:
            return np.stack(
                [(uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy], axis=1
            )
        pts = cv2.undistortPoints(
            uv.reshape(-1, 1, 2),
            self.K,
            np.asarray(self.dist),
            criteria=UNDISTORT_CRITERIA,
        )
        return pts.reshape(-1, 2)

    def backproject(self, uv, depth) -> np.ndarray:
        """Pixels (N, 2) and depths Z (N,) in metres -> (N, 3) optical-frame points.

        ``p_c = Z * (x, y, 1)`` with (x, y) the undistorted normalised coordinates.
        """
        xy = self.undistort_pixels(uv)
        z = np.broadcast_to(np.asarray(depth, dtype=float).reshape(-1), (len(xy),))
        return np.stack([xy[:, 0] * z, xy[:, 1] * z, z], axis=1)

    def backproject_world(self, uv, depth) -> np.ndarray:
        """Like :meth:`backproject` but in world coordinates."""
        return transform_points(self.T_world_camera, self.backproject(uv, depth))

    def ray_directions(self, uv) -> np.ndarray:
        """Unit viewing-ray directions (N, 3) in the optical frame through pixels ``uv``."""
        xy = self.undistort_pixels(uv)
        d = np.concatenate([xy, np.ones((len(xy), 1))], axis=1)
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    # --- records ----------------------------------------------------------------------
    def to_record(self) -> dict[str, Any]:
        """The ``camera`` field of a synthetic image record: ``{"K", "dist", "T_world_camera"}``."""
        return {
            "K": self.K.tolist(),
            "dist": list(self.dist),
            "T_world_camera": self.T_world_camera.tolist(),
        }

    @classmethod
    def from_record(
        cls, rec: dict[str, Any], width: int | None = None, height: int | None = None
    ) -> Camera:
        """Rebuild a camera from a record's ``camera`` field (size from the record or arguments)."""
        try:
            K = np.asarray(rec["K"], dtype=float)
            w = int(rec.get("width", width))
            h = int(rec.get("height", height))
            return cls(
                width=w,
                height=h,
                fx=float(K[0, 0]),
                fy=float(K[1, 1]),
                cx=float(K[0, 2]),
                cy=float(K[1, 2]),
                dist=tuple(rec.get("dist", (0.0,) * 5)),
                T_world_camera=np.asarray(rec.get("T_world_camera", np.eye(4)), dtype=float),
            )
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise DetservoError(f"malformed camera record: {exc}") from None


UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
"""Iteration limits of ``cv2.undistortPoints`` (the inverse of the distortion model)."""


def is_distorted(dist) -> bool:
    """True unless ``dist`` is None or all zeros (a pinhole image)."""
    return dist is not None and any(float(d) != 0.0 for d in dist)


def project_points(points_cam, K, dist=None) -> np.ndarray:
    """(N, 3) optical-frame points with Z > 0 -> (N, 2) pixels: the module's equations,
    through the lens when ``dist`` is distorted (:func:`is_distorted`)."""
    P = np.asarray(points_cam, dtype=np.float64).reshape(-1, 3)
    x, y = P[:, 0] / P[:, 2], P[:, 1] / P[:, 2]
    if is_distorted(dist):
        x, y = distort_normalised(x, y, dist)
    return np.stack([K[0][0] * x + K[0][2], K[1][1] * y + K[1][2]], axis=1)


def points_box(points_cam, K, dist=None) -> np.ndarray:
    """The tight box (xyxy px) of optical-frame points (Z > 0) projected by
    :func:`project_points`."""
    uv = project_points(points_cam, K, dist)
    return np.concatenate([uv.min(axis=0), uv.max(axis=0)])


def distort_normalised(x: np.ndarray, y: np.ndarray, dist) -> tuple[np.ndarray, np.ndarray]:
    """Apply the Brown-Conrady model (module doc) to normalised coordinates."""
    k1, k2, p1, p2, k3 = dist
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xd, yd


def undistort_box(box, K, dist, samples: int = 17) -> np.ndarray:
    """A box (xyxy px) detected in a distorted image -> the object's box in the ideal
    pinhole image with the same ``K`` (what
    :func:`~detservo.geometry.triangulate.triangulate` assumes).

    Distortion bends the object's outline, and the detected box touches it at unknown
    points of its edges. Each edge is sampled at ``samples`` points, every point is
    undistorted (the inverse of the module's model, iterated by ``cv2.undistortPoints``)
    and re-projected with ``K`` (``u' = fx x + cx``, ``v' = fy y + cy``); the ideal box is
    the innermost of each edge's points:

        u1' = max u'(left edge),  u2' = min u'(right edge),
        v1' = max v'(top edge),   v2' = min v'(bottom edge).

    Why innermost: the object's outline lies inside the detected box, and the
    distortion maps u (v) monotonically along each edge's normal, so an outline
    straight in the ideal image (a level camera's view of a vertical edge) lies at or
    inside every undistorted edge point and touches the innermost one. Exact for
    straight silhouette edges; for a curved one (a cylinder's bottom ellipse) an
    approximation, which :func:`~detservo.geometry.triangulate.triangulate` corrects
    with the object model (``tests/geometry/test_undistort_box.py`` measures both).
    """
    b = np.asarray(box, dtype=np.float64).reshape(4)
    if not is_distorted(dist):
        return b.copy()
    u1, v1, u2, v2 = b
    t = np.linspace(0.0, 1.0, samples)
    us, vs = u1 + (u2 - u1) * t, v1 + (v2 - v1) * t
    n = samples
    edges = np.concatenate(
        [
            np.c_[np.full(n, u1), vs],  # left
            np.c_[np.full(n, u2), vs],  # right
            np.c_[us, np.full(n, v1)],  # top
            np.c_[us, np.full(n, v2)],  # bottom
        ]
    )
    K = np.asarray(K, dtype=np.float64)
    q = cv2.undistortPoints(
        edges.reshape(-1, 1, 2),
        K,
        np.asarray(dist, dtype=np.float64),
        P=K,
        criteria=UNDISTORT_CRITERIA,
    ).reshape(4, n, 2)
    return np.array([q[0, :, 0].max(), q[2, :, 1].max(), q[1, :, 0].min(), q[3, :, 1].min()])


def paper_camera(T_world_camera: np.ndarray | None = None) -> Camera:
    """The paper-era gripper camera (640 x 480, fx = fy = 618.43, no distortion)."""
    return Camera(T_world_camera=np.eye(4) if T_world_camera is None else T_world_camera)
