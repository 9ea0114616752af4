"""Ground truth for the scene tests, computed without the renderer's code path."""

import cv2
import numpy as np


def surface_points(obj_record: dict, kind: str, n: int = 64) -> np.ndarray:
    """Points on the object's 3D surface (world frame) from an annotation's ``object`` field.

    A workpiece is the cylinder of diameter sx and height sz; other objects are the
    box [-sx/2, sx/2] x [-sy/2, sy/2] x [0, sz]; both in the frame T_world_object.
    """
    T = np.asarray(obj_record["T_world_object"], float)
    sx, sy, sz = obj_record["size"]
    if kind == "workpiece":
        a = np.linspace(0, 2 * np.pi, 8 * n, endpoint=False)
        z = np.linspace(0, sz, 5)
        A, Z = np.meshgrid(a, z)
        local = np.stack(
            [sx / 2 * np.cos(A.ravel()), sx / 2 * np.sin(A.ravel()), Z.ravel()], axis=1
        )
    else:
        g = np.linspace(-0.5, 0.5, n)
        X, Y, Z = np.meshgrid(g * sx, g * sy, (g + 0.5) * sz)
        pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
        on_face = (
            (np.abs(np.abs(X.ravel()) - sx / 2) < 1e-12)
            | (np.abs(np.abs(Y.ravel()) - sy / 2) < 1e-12)
            | (np.abs(Z.ravel()) < 1e-12)
            | (np.abs(Z.ravel() - sz) < 1e-12)
        )
        local = pts[on_face]
    return local @ T[:3, :3].T + T[:3, 3]


def projected_box(camera_record: dict, points_world: np.ndarray) -> np.ndarray:
    """xyxy box of the points projected by cv2.projectPoints with the record's camera."""
    T_wc = np.asarray(camera_record["T_world_camera"], float)
    R_cw = T_wc[:3, :3].T
    t_cw = -R_cw @ T_wc[:3, 3]
    rvec, _ = cv2.Rodrigues(R_cw)
    uv, _ = cv2.projectPoints(
        points_world.reshape(-1, 1, 3),
        rvec,
        t_cw,
        np.asarray(camera_record["K"], float),
        np.asarray(camera_record["dist"], float),
    )
    uv = uv.reshape(-1, 2)
    return np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])


def ray_cylinder_depth(camera_record: dict, u: float, v: float, obj_record: dict) -> float:
    """Camera-frame Z of the first hit of pixel (u, v)'s ray with the workpiece cylinder."""
    K = np.asarray(camera_record["K"], float)
    T_wc = np.asarray(camera_record["T_world_camera"], float)
    d_cam = np.linalg.solve(K, [u, v, 1.0])  # Z component 1: t is the depth
    T_wo = np.asarray(obj_record["T_world_object"], float)
    T_ow = np.linalg.inv(T_wo)
    o = (T_ow @ np.append(T_wc[:3, 3], 1.0))[:3]
    d = T_ow[:3, :3] @ (T_wc[:3, :3] @ d_cam)
    r = obj_record["size"][0] / 2
    h = obj_record["size"][2]
    hits = []
    a = d[0] ** 2 + d[1] ** 2
    b = 2 * (o[0] * d[0] + o[1] * d[1])
    c = o[0] ** 2 + o[1] ** 2 - r * r
    disc = b * b - 4 * a * c
    if a > 0 and disc >= 0:
        for t in ((-b - np.sqrt(disc)) / (2 * a), (-b + np.sqrt(disc)) / (2 * a)):
            if t > 0 and 0 <= o[2] + t * d[2] <= h:
                hits.append(t)
    for zc in (0.0, h):
        if abs(d[2]) > 1e-12:
            t = (zc - o[2]) / d[2]
            p = o + t * d
            if t > 0 and p[0] ** 2 + p[1] ** 2 <= r * r:
                hits.append(t)
    return min(hits) if hits else np.inf
