"""The oracle detector: ground-truth boxes of the scene's labelled objects, with noise,
misses and false positives (seeded), for the simulator and the bench.

Two ways to get the true box of each labelled object (workpiece, belt-end conveyor
label, slide front) of a :class:`~detservo.scene.World`:

- ``analytic`` (no rendering, fast): the object's outline points in the world frame
  (a workpiece: two rings of its cylinder, radius ``size[0]/2``, height ``size[2]``; a
  conveyor label: the 8 corners of its box; the slide: the 4 corners of its front face,
  since its walls hide the sides), moved into the camera frame
  ``p_cam = T_world_camera^-1 p_world`` and projected ``u = K p_cam / z`` (through the
  camera's lens distortion first when ``dist`` is not zero); the box is the points' extent. A face label counts only when the camera is on its outer side (the
  ``facing`` test of :mod:`detservo.scene.labels`). Occlusion between objects is *not*
  modelled (in the RCLL approach views nothing stands between camera and target);
- ``rendered``: the boxes of :func:`detservo.scene.compute_labels` on a rendered
  instance buffer (occlusion included).

Either way an object gets no box when it lies behind the camera (any point at z <= 2 cm),
is cut by the image border (triangulation needs the whole silhouette), or is smaller
than ``min_size_px``. Then, per frame and object, independently:

    miss        with probability ``miss``;
    box noise   box + N(0, noise_px^2) per coordinate (px);
    false positives: Poisson(``false_positives``) boxes of a random class, uniform
                position, 10-80 px wide and high, score 0.5.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from detservo.geometry.camera import points_box
from detservo.scene.world import LABEL_CLASSES, World


@dataclass(frozen=True)
class OracleConfig:
    """Noise model of the oracle (see the module docstring); px, probabilities, 1/frame."""

    noise_px: float = 0.0
    miss: float = 0.0
    false_positives: float = 0.0
    score: float = 0.9
    min_size_px: float = 2.0

    def __post_init__(self):
        if not (math.isfinite(self.noise_px) and self.noise_px >= 0):
            raise ValueError(f"noise_px must be >= 0, got {self.noise_px}")
        if not 0.0 <= self.miss <= 1.0:
            raise ValueError(f"miss must be in [0, 1], got {self.miss}")
        if not (math.isfinite(self.false_positives) and self.false_positives >= 0):
            raise ValueError(f"false_positives must be >= 0, got {self.false_positives}")


def outline_points(kind: str, T_world_object: np.ndarray, size, n_ring: int = 72) -> np.ndarray:
    """World-frame outline points (N, 3) of a labelled object (module docstring)."""
    T = np.asarray(T_world_object, dtype=np.float64)
    sx, sy, sz = (float(s) for s in size)
    if kind == "workpiece":
        phi = np.linspace(0.0, 2 * np.pi, n_ring, endpoint=False)
        r = 0.5 * sx
        ring = np.c_[r * np.cos(phi), r * np.sin(phi), np.zeros(n_ring)]
        local = np.vstack([ring, ring + np.array([0.0, 0.0, sz])])
    elif kind == "slide":  # the front face only, at the object's +x end
        local = np.array(
            [[0.5 * sx, y, z] for y in (-0.5 * sy, 0.5 * sy) for z in (0.0, sz)], dtype=np.float64
        )
    else:
        local = np.array(
            [
                [x, y, z]
                for x in (-0.5 * sx, 0.5 * sx)
                for y in (-0.5 * sy, 0.5 * sy)
                for z in (0.0, sz)
            ],
            dtype=np.float64,
        )
    return (T[:3, :3] @ local.T).T + T[:3, 3]


def project_box(
    points_world, T_world_camera, K, size, T_camera_world=None, dist=None
) -> np.ndarray | None:
    """Box (xyxy px) of the points seen by the camera, or None (behind, cut, off).

    ``dist`` (k1, k2, p1, p2, k3): the lens (:func:`~detservo.geometry.camera.points_box`);
    None or zeros: pinhole."""
    T_cw = rigid_inverse(T_world_camera) if T_camera_world is None else T_camera_world
    P = np.asarray(points_world) @ T_cw[:3, :3].T + T_cw[:3, 3]
    if np.any(P[:, 2] <= 0.02):
        return None
    box = points_box(P, K, dist)
    W, H = size
    if box[0] < 0 or box[1] < 0 or box[2] > W - 1 or box[3] > H - 1:
        return None
    return box


def rigid_inverse(T) -> np.ndarray:
    """``T^-1`` of a rigid 4x4 transform: ``[R^T, -R^T t]``."""
    T = np.asarray(T, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


class OracleDetector:
    """Ground-truth detections of ``world`` with the noise of ``cfg`` (seeded).

    ``hidden``: instance ids that get no box (e.g. the workpiece held in the gripper).
    ``dist``: the camera's distortion (k1, k2, p1, p2, k3); boxes are in the distorted image.
    Call :meth:`analytic` with a camera pose, or :meth:`from_render` with a render result.
    Returns ``[(box_xyxy, class_id, score), ...]``, class ids in
    :data:`~detservo.scene.world.LABEL_CLASSES` order.
    """

    def __init__(
        self,
        world: World,
        K,
        size,
        cfg: OracleConfig | None = None,
        seed: int = 0,
        dist=(0.0, 0.0, 0.0, 0.0, 0.0),
    ):
        self.world = world
        self.K = np.asarray(K, dtype=np.float64)
        self.dist = tuple(float(d) for d in dist)
        self.size = (int(size[0]), int(size[1]))
        self.cfg = cfg or OracleConfig()
        self.rng = np.random.default_rng(seed)
        self.hidden: set[int] = set()
        self._cache_version = -1
        self._outlines: list[tuple[int, int, np.ndarray, np.ndarray | None, np.ndarray]] = []

    def _refresh(self) -> None:
        if self._cache_version == self.world.version:
            return
        self._outlines = []
        for inst, obj in sorted(self.world.objects.items()):
            if obj.kind not in LABEL_CLASSES:
                continue
            pts = outline_points(obj.kind, obj.T_world_object, obj.size)
            self._outlines.append(
                (inst, obj.class_id, pts, obj.facing, obj.T_world_object[:3, 3].copy())
            )
        self._cache_version = self.world.version

    def true_boxes(self, T_world_camera: np.ndarray) -> list[tuple[int, int, np.ndarray]]:
        """``(instance, class_id, box)`` of every object the camera sees whole (no noise)."""
        self._refresh()
        eye = np.asarray(T_world_camera)[:3, 3]
        T_cw = rigid_inverse(T_world_camera)
        out = []
        for inst, cid, pts, facing, centre in self._outlines:
            if inst in self.hidden:
                continue
            if facing is not None and float(facing @ (eye - centre)) <= 0:
                continue
            if float(T_cw[2, :3] @ centre + T_cw[2, 3]) <= 0.0:  # centre behind the camera
                continue
            box = project_box(pts, T_world_camera, self.K, self.size, T_cw, self.dist)
            if box is None or min(box[2] - box[0], box[3] - box[1]) < self.cfg.min_size_px:
                continue
            out.append((inst, cid, box))
        return out

    def analytic(self, T_world_camera: np.ndarray) -> list[tuple[np.ndarray, int, float]]:
        return self._corrupt(self.true_boxes(T_world_camera))

    def from_render(self, result) -> list[tuple[np.ndarray, int, float]]:
        from detservo.scene.labels import compute_labels

        _W, _H = self.size
        boxes = []
        for lab in compute_labels(result, self.world, min_size=self.cfg.min_size_px):
            if lab.instance in self.hidden or lab.truncated:
                continue
            boxes.append((lab.instance, lab.class_id, lab.box))
        return self._corrupt(boxes)

    def _corrupt(self, boxes) -> list[tuple[np.ndarray, int, float]]:
        c, rng = self.cfg, self.rng
        dets = []
        for _inst, cid, box in boxes:
            # draw every random number whether or not it is used: the stream stays aligned
            drop = rng.random() < c.miss
            noise = rng.normal(0.0, 1.0, 4) * c.noise_px
            if not drop:
                b = box + noise
                if b[2] > b[0] and b[3] > b[1]:
                    dets.append((b, int(cid), c.score))
        n_fp = rng.poisson(c.false_positives) if c.false_positives > 0 else 0
        W, H = self.size
        for _ in range(n_fp):
            w, h = rng.uniform(10, 80, 2)
            x0, y0 = rng.uniform(0, W - w), rng.uniform(0, H - h)
            dets.append(
                (np.array([x0, y0, x0 + w, y0 + h]), int(rng.integers(len(LABEL_CLASSES))), 0.5)
            )
        return dets
