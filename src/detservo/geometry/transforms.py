"""SE(3) helpers on 4x4 homogeneous matrices.

A pose ``T_a_b`` maps coordinates in frame ``b`` to frame ``a``:
``p_a = R_a_b @ p_b + t_a_b``, with ``T_a_b = [[R_a_b, t_a_b], [0, 0, 0, 1]]``.
Chains compose left to right: ``T_a_c = T_a_b @ T_b_c``. Metres and radians;
world frames x forward, y left, z up; camera optical frame x right, y down, z forward.
"""

from __future__ import annotations

import numpy as np


def rot_x(angle: float) -> np.ndarray:
    """Rotation by ``angle`` (rad) about x: right-handed, counter-clockwise seen from +x."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    """Rotation by ``angle`` (rad) about y."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    """Rotation by ``angle`` (rad) about z (yaw, counter-clockwise seen from above)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_T(R: np.ndarray | None = None, t=(0.0, 0.0, 0.0)) -> np.ndarray:
    """The 4x4 pose with rotation ``R`` (3x3, default identity) and translation ``t`` (m)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=float)
    return T


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a rigid pose: ``T_b_a = [[R^T, -R^T t], [0, 1]]`` for ``T = T_a_b``."""
    R = T[:3, :3]
    t = T[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def transform_points(T: np.ndarray, points) -> np.ndarray:
    """Apply ``T`` to (N, 3) points: ``p' = R p + t`` (returns (N, 3) float64)."""
    P = np.asarray(points, dtype=float).reshape(-1, 3)
    return P @ T[:3, :3].T + T[:3, 3]


def planar_pose(x: float, y: float, yaw: float, z: float = 0.0) -> np.ndarray:
    """The 4x4 pose of a planar pose (x, y, yaw) lifted to height ``z``: ``Rz(yaw)``, ``(x, y, z)``."""
    return make_T(rot_z(yaw), (x, y, z))


def look_at(eye, target, up=(0.0, 0.0, 1.0), roll: float = 0.0) -> np.ndarray:
    """``T_world_camera`` of an optical-frame camera at ``eye`` whose z axis points at ``target``.

    Optical frame: z forward (towards ``target``), x right, y down, with the image "up"
    (-y) as close to the world ``up`` vector as possible; ``roll`` (rad) then turns the
    camera about its own z axis (positive: image content turns clockwise).
    """
    eye = np.asarray(eye, dtype=float)
    z = np.asarray(target, dtype=float) - eye
    n = np.linalg.norm(z)
    if n < 1e-12:
        raise ValueError("look_at: eye and target coincide")
    z /= n
    up = np.asarray(up, dtype=float)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:  # looking straight along up: pick any x
        x = np.cross(z, [1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z], axis=1) @ rot_z(roll)
    return make_T(R, eye)


def is_rigid(T: np.ndarray, tol: float = 1e-6) -> bool:
    """True when ``T`` is a 4x4 proper rigid transform (orthonormal R, det +1, last row 0 0 0 1)."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        return False
    R = T[:3, :3]
    return bool(
        np.allclose(R.T @ R, np.eye(3), atol=tol)
        and abs(np.linalg.det(R) - 1.0) < tol
        and np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=tol)
    )
