"""SE(2) helpers for planar poses ``(x, y, yaw)``.

A planar pose ``T_a_b = (x, y, yaw)`` places frame ``b`` in frame ``a``: the origin of
``b`` is at ``(x, y)`` in ``a`` and its x axis is rotated by ``yaw`` (radians,
counter-clockwise seen from above, z up). As a homogeneous matrix::

    T_a_b = [[cos yaw, -sin yaw, x],
             [sin yaw,  cos yaw, y],
             [0,        0,       1]]

so a point ``p_b`` in ``b`` is ``p_a = R(yaw) p_b + (x, y)`` in ``a``. Composition
``T_a_c = compose(T_a_b, T_b_c)`` and inversion follow the matrix product. Angles are
always returned wrapped to ``[-pi, pi)``.
"""

from __future__ import annotations

import math

import numpy as np

Pose2 = tuple[float, float, float]


def wrap_angle(a: float | np.ndarray) -> float | np.ndarray:
    """Wrap an angle (radians) to ``[-pi, pi)``: ``a - 2 pi floor((a + pi) / 2 pi)``."""
    if isinstance(a, np.ndarray):
        return (a + np.pi) % (2.0 * np.pi) - np.pi
    return (float(a) + math.pi) % (2.0 * math.pi) - math.pi


def compose(T_a_b: Pose2, T_b_c: Pose2) -> Pose2:
    """``T_a_c = T_a_b * T_b_c``: ``t_ac = t_ab + R(yaw_ab) t_bc``, ``yaw_ac = yaw_ab + yaw_bc``."""
    xa, ya, ta = T_a_b
    xb, yb, tb = T_b_c
    c, s = math.cos(ta), math.sin(ta)
    return (xa + c * xb - s * yb, ya + s * xb + c * yb, wrap_angle(ta + tb))


def inverse(T_a_b: Pose2) -> Pose2:
    """``T_b_a = T_a_b^-1``: ``t_ba = -R(yaw)^T t_ab``, ``yaw_ba = -yaw``."""
    x, y, t = T_a_b
    c, s = math.cos(t), math.sin(t)
    return (-c * x - s * y, s * x - c * y, wrap_angle(-t))


def relative(T_w_a: Pose2, T_w_b: Pose2) -> Pose2:
    """``T_a_b = T_w_a^-1 * T_w_b``: pose ``b`` seen from ``a`` (e.g. a target in the base frame)."""
    return compose(inverse(T_w_a), T_w_b)


def transform_points(T_a_b: Pose2, points_b: np.ndarray) -> np.ndarray:
    """Map points ``(N, 2)`` (or one ``(2,)``) from frame ``b`` to frame ``a``: ``R p + t``."""
    p = np.asarray(points_b, dtype=np.float64)
    x, y, t = T_a_b
    c, s = math.cos(t), math.sin(t)
    R = np.array([[c, -s], [s, c]])
    return p @ R.T + np.array([x, y])


def to_matrix(T_a_b: Pose2) -> np.ndarray:
    """The 3x3 homogeneous matrix of a planar pose."""
    x, y, t = T_a_b
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def from_matrix(M: np.ndarray) -> Pose2:
    """The planar pose of a 3x3 homogeneous matrix (or the x/y/yaw part of a 4x4 one)."""
    M = np.asarray(M, dtype=np.float64)
    if M.shape == (4, 4):
        return (float(M[0, 3]), float(M[1, 3]), float(math.atan2(M[1, 0], M[0, 0])))
    return (float(M[0, 2]), float(M[1, 2]), float(math.atan2(M[1, 0], M[0, 0])))


def to_matrix3d(T_a_b: Pose2, z: float = 0.0) -> np.ndarray:
    """The 4x4 pose of a planar pose lifted to 3D (rotation about z, height ``z``)."""
    x, y, t = T_a_b
    c, s = math.cos(t), math.sin(t)
    M = np.eye(4)
    M[:2, :2] = [[c, -s], [s, c]]
    M[:3, 3] = (x, y, z)
    return M
