"""Detection labels from a rendered instance buffer.

For each labelled object (the world's ``label_classes``: workpiece, conveyor, slide,
and in a randomized world the generic shapes too) seen in a render:

- ``box``: the tight box of its visible pixels, xyxy in the camera model's pixel
  coordinates (pixel centres at integers): [u_min, v_min, u_max, v_max] are the
  centres of the extreme visible pixels. The rasteriser (OpenCV's polygon fill)
  covers a pixel when the projected surface comes within half a pixel of its
  centre, so these centres estimate the continuous projected extent to +-0.5 px.
  Boxes under ``min_size`` px (about two pixels' worth of object) get no label;
- ``visibility`` = visible pixels / pixels of its unoccluded silhouette, where the
  silhouette is the convex hull of its projected front faces (all labelled
  objects are convex); silhouette parts outside the image count by their area;
- ``truncated``: the silhouette reaches past the image border.

With lens distortion the renderer draws a larger undistorted canvas first;
visibility is then counted there (occlusion only, not the image border), the box
and the border test in the distorted image.

A conveyor or slide label exists only for the end that faces the camera: the
camera centre must lie on the outer side of the machine face (``facing``).
Objects under ``min_visibility`` get no label; their pixels stay in the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from detservo.scene.render import RenderResult
from detservo.scene.world import SceneObject, World


@dataclass
class Label:
    instance: int
    class_id: int
    box: np.ndarray  # (4,) xyxy
    visibility: float
    truncated: bool
    visible_pixels: int
    object: SceneObject


def compute_labels(
    result: RenderResult, world: World, min_visibility: float = 0.0, min_size: float = 1.0
) -> list[Label]:
    """The labels of ``result`` (see module doc), in instance order."""
    ids = result.instance_ids
    h, w = ids.shape
    canvas = result.canvas_ids if result.canvas_ids is not None else ids
    ch, cw = canvas.shape
    ox, oy = result.canvas_offset
    distorted = result.camera.has_distortion
    counts = np.bincount(canvas.ravel(), minlength=max(world.objects, default=0) + 1)
    eye = result.camera.position
    labels = []
    for inst in sorted(result.silhouettes):
        obj = world.objects[inst]
        visible = int(counts[inst])
        if visible == 0:
            continue
        if obj.facing is not None and float(obj.facing @ (eye - obj.T_world_object[:3, 3])) <= 0:
            continue
        hull = cv2.convexHull(result.silhouettes[inst].astype(np.float32)).reshape(-1, 2)
        total = _silhouette_pixels(hull, cw, ch)
        visibility = min(1.0, visible / max(total, 1.0))
        if visibility < min_visibility:
            continue
        lo = hull.min(axis=0) - (ox, oy)
        hi = hull.max(axis=0) - (ox, oy)
        truncated = bool(lo[0] < -0.5 or lo[1] < -0.5 or hi[0] > w - 0.5 or hi[1] > h - 0.5)
        if distorted:
            x0, y0, x1, y1 = 0, 0, w, h
        else:
            x0 = max(0, int(np.floor(lo[0])) - 1)
            y0 = max(0, int(np.floor(lo[1])) - 1)
            x1 = min(w, int(np.ceil(hi[0])) + 2)
            y1 = min(h, int(np.ceil(hi[1])) + 2)
        m = ids[y0:y1, x0:x1] == inst
        rows = np.flatnonzero(m.any(axis=1))
        cols = np.flatnonzero(m.any(axis=0))
        if len(rows) == 0:
            continue
        r0, r1 = y0 + rows[0], y0 + rows[-1]
        c0, c1 = x0 + cols[0], x0 + cols[-1]
        if distorted:
            truncated = truncated or bool(r0 == 0 or c0 == 0 or r1 == h - 1 or c1 == w - 1)
        if c1 - c0 < min_size or r1 - r0 < min_size:
            continue
        box = np.array([c0, r0, c1, r1], dtype=float)
        labels.append(
            Label(inst, world.class_id(obj), box, float(visibility), truncated, visible, obj)
        )
    return labels


def _silhouette_pixels(hull: np.ndarray, width: int, height: int) -> float:
    """Pixels the hull covers inside the canvas (rasterised like the faces) plus its area outside."""
    lo = np.floor(hull.min(axis=0)).astype(int)
    hi = np.ceil(hull.max(axis=0)).astype(int)
    x0, y0 = max(0, lo[0] - 1), max(0, lo[1] - 1)
    x1, y1 = min(width, hi[0] + 2), min(height, hi[1] + 2)
    inside = 0
    if x0 < x1 and y0 < y1:
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        pts = np.round((hull.astype(np.float64) - (x0, y0)) * 16.0).astype(np.int32)
        cv2.fillConvexPoly(mask, pts, 1, cv2.LINE_8, 4)
        inside = int(np.count_nonzero(mask))
    full = float(cv2.contourArea(hull))
    rect = np.array(
        [[-0.5, -0.5], [width - 0.5, -0.5], [width - 0.5, height - 0.5], [-0.5, height - 0.5]],
        np.float32,
    )
    clipped, _ = cv2.intersectConvexConvex(hull.astype(np.float32), rect)
    outside = max(0.0, full - float(clipped))
    return inside + outside
