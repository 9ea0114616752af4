"""Z-buffered rasterisation of planar convex polygons (numpy + OpenCV).

For a plane n . X = d in the camera optical frame, the point hit by the ray of pixel
(u, v) is X = Z (x, y, 1) with x = (u - cx)/fx, y = (v - cy)/fy, so

    1/Z = (n_x x + n_y y + n_z) / d = a u + b v + c,

an affine function of the pixel. Each polygon is filled (``cv2.fillConvexPoly``,
1/16 px vertex precision) into a mask over its bounding box; the buffer keeps, per
pixel, the largest 1/Z seen (the nearest surface) and the id of the face that gave it.
Depth is exact at pixel centres for planar faces; 1/Z is clamped to the range of
the polygon's vertices so pixels on the polygon's rim cannot extrapolate.
"""

from __future__ import annotations

import cv2
import numpy as np

NEAR = 0.01
"""Near clipping plane (m): geometry closer than this to the camera is cut away."""


class ZBuffer:
    """Inverse depth (float32, 0 = nothing) and face id (int32, 0 = background) per pixel."""

    def __init__(self, width: int, height: int, fx: float, fy: float, cx: float, cy: float):
        self.width, self.height = width, height
        self.fx, self.fy, self.cx, self.cy = fx, fy, cx, cy
        self.inv_depth = np.zeros((height, width), np.float32)
        self.face_id = np.zeros((height, width), np.int32)
        self._u = np.arange(width, dtype=np.float32)
        self._v = np.arange(height, dtype=np.float32)
        self._f = np.array([fx, fy])
        self._c = np.array([cx, cy])

    def project(self, P: np.ndarray) -> np.ndarray:
        """(k, 3) optical-frame points (Z > 0) -> (k, 2) pinhole pixels."""
        return P[:, :2] / P[:, 2:3] * self._f + self._c

    def draw(self, P: np.ndarray, normal: np.ndarray, face_id: int) -> np.ndarray | None:
        """Rasterise the convex polygon ``P`` (k, 3, optical frame) with plane normal ``normal``.

        Returns the polygon's projected vertices (after near clipping), or None when
        nothing of it lies in front of the camera.
        """
        z = P[:, 2]
        zmin = z.min()
        if zmin < NEAR:
            P = clip_near(P, NEAR)
            if len(P) < 3:
                return None
            z = P[:, 2]
            zmin = z.min()
        uv = P[:, :2] / P[:, 2:3] * self._f + self._c
        lo = uv.min(axis=0)
        hi = uv.max(axis=0)
        x0 = max(0, int(np.ceil(lo[0])) - 1)
        y0 = max(0, int(np.ceil(lo[1])) - 1)
        x1 = min(self.width, int(np.floor(hi[0])) + 2)
        y1 = min(self.height, int(np.floor(hi[1])) + 2)
        if x0 >= x1 or y0 >= y1:
            return uv
        nx, ny, nz = float(normal[0]), float(normal[1]), float(normal[2])
        d = nx * P[0, 0] + ny * P[0, 1] + nz * P[0, 2]
        if abs(d) < 1e-12:  # seen edge-on
            return uv
        a = nx / (self.fx * d)
        b = ny / (self.fy * d)
        c = (nz - nx * self.cx / self.fx - ny * self.cy / self.fy) / d
        pts = ((uv - (x0, y0)) * 16.0 + 0.5).astype(np.int32)
        self._fill(x0, y0, x1, y1, a, b, c, 1.0 / zmin, pts, face_id)
        return uv

    def draw_batch(
        self, P: np.ndarray, normals: np.ndarray, first_id: int
    ) -> list[np.ndarray | None]:
        """:meth:`draw` for k polygons of m vertices at once: ``P`` (k, m, 3), ``normals`` (k, 3).

        Polygon i gets face id ``first_id + i``. Returns, per polygon, its projected
        vertices (None when it lies behind the near plane).
        """
        k = len(P)
        out: list[np.ndarray | None] = [None] * k
        z = P[:, :, 2]
        zmin = z.min(axis=1)
        near = zmin < NEAR
        for i in np.flatnonzero(near):
            out[i] = self.draw(P[i], normals[i], first_id + int(i))
        ok = np.flatnonzero(~near)
        if len(ok) == 0:
            return out
        Q = P[ok]
        uv = Q[:, :, :2] / Q[:, :, 2:3] * self._f + self._c  # (n, m, 2)
        lo = uv.min(axis=1)
        hi = uv.max(axis=1)
        x0 = np.maximum(0, np.ceil(lo[:, 0]).astype(np.int64) - 1)
        y0 = np.maximum(0, np.ceil(lo[:, 1]).astype(np.int64) - 1)
        x1 = np.minimum(self.width, np.floor(hi[:, 0]).astype(np.int64) + 2)
        y1 = np.minimum(self.height, np.floor(hi[:, 1]).astype(np.int64) + 2)
        n = normals[ok]
        d = np.einsum("ij,ij->i", n, Q[:, 0])
        todo = (x0 < x1) & (y0 < y1) & (np.abs(d) > 1e-12)
        with np.errstate(divide="ignore", invalid="ignore"):
            a = n[:, 0] / (self.fx * d)
            b = n[:, 1] / (self.fy * d)
            c = (n[:, 2] - n[:, 0] * self.cx / self.fx - n[:, 1] * self.cy / self.fy) / d
        corner = np.stack([x0, y0], axis=1)[:, None, :]
        pts = ((uv - corner) * 16.0 + 0.5).astype(np.int32)
        iz_max = 1.0 / zmin[ok]
        for j in np.flatnonzero(todo).tolist():
            self._fill(
                int(x0[j]), int(y0[j]), int(x1[j]), int(y1[j]),
                float(a[j]), float(b[j]), float(c[j]), float(iz_max[j]), pts[j], first_id + int(ok[j]),
            )  # fmt: skip
        for j, i in enumerate(ok.tolist()):
            out[i] = uv[j]
        return out

    def _fill(self, x0, y0, x1, y1, a, b, c, iz_max, pts, face_id) -> None:
        """Z-test the plane 1/Z = a u + b v + c over the ROI inside polygon ``pts`` (1/16 px)."""
        inv_z = (np.float32(a) * self._u[x0:x1])[None, :] + (
            np.float32(b) * self._v[y0:y1] + np.float32(c)
        )[:, None]
        np.minimum(inv_z, np.float32(iz_max), out=inv_z)  # no rim pixel nearer than the face
        mask = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.fillConvexPoly(mask, pts, 1, cv2.LINE_8, 4)
        buf = self.inv_depth[y0:y1, x0:x1]
        win = inv_z > buf
        win &= mask.view(bool)
        np.copyto(buf, inv_z, where=win)
        np.copyto(self.face_id[y0:y1, x0:x1], face_id, where=win)

    def depth(self) -> np.ndarray:
        """Depth Z (m, float32) per pixel; 0 where nothing was drawn."""
        out = np.zeros_like(self.inv_depth)
        np.divide(1.0, self.inv_depth, out=out, where=self.inv_depth > 0)
        return out


def clip_near(P: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of polygon ``P`` (k, 3) to the half-space Z >= near."""
    out = []
    k = len(P)
    for i in range(k):
        a, b = P[i], P[(i + 1) % k]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out).reshape(-1, 3)
