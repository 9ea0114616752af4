"""Convex solid primitives of the synthetic world and their faces seen from a camera.

Every primitive has a pose ``T_world`` whose frame sits at the centre of the
primitive's bottom face, z up (the DESIGN.md object-frame convention), a colour
(linear RGB in 0..1) and the instance id of the scene object it belongs to.

- :class:`Box`: x in [-sx/2, sx/2], y in [-sy/2, sy/2], z in [0, sz].
- :class:`Cylinder`: x^2 + y^2 <= r^2, z in [0, h]. Tessellated per view so that
  the two silhouette generators (the lines where view rays graze the mantle) are
  polygon edges: the outline is exact, only the mantle's interior is a polygon
  (depth error at most r (1 - cos(dphi/2)), about 0.1 mm for a workpiece).
- :class:`Plate`: a one-sided rectangle x in [-sx/2, sx/2], y in [-sy/2, sy/2] at
  z = 0, seen from +z, optionally textured: texture column = (x/sx + 1/2) W,
  row = (1/2 - y/sy) H.

:func:`faces_of` turns a primitive into the faces that face the camera, as
``Face`` records holding world-frame vertices and the outward unit normal.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

BOX_FACES = (
    (0, 3, 2, 1),  # bottom (z = 0), normal -z
    (4, 5, 6, 7),  # top (z = sz), normal +z
    (0, 1, 5, 4),  # y = -sy/2, normal -y
    (2, 3, 7, 6),  # y = +sy/2, normal +y
    (1, 2, 6, 5),  # x = +sx/2, normal +x
    (3, 0, 4, 7),  # x = -sx/2, normal -x
)
BOX_NORMALS = np.array(
    [[0, 0, -1], [0, 0, 1], [0, -1, 0], [0, 1, 0], [1, 0, 0], [-1, 0, 0]], dtype=float
)


@dataclass
class Box:
    """An oriented box; frame at the centre of its bottom face (module doc)."""

    T_world: np.ndarray
    size: tuple[float, float, float]
    colour: tuple[float, float, float]
    instance: int = 0
    _vertices: np.ndarray | None = field(default=None, repr=False)

    def vertices(self) -> np.ndarray:
        """The 8 corners in world coordinates, (8, 3): bottom ring then top ring."""
        if self._vertices is None:
            sx, sy, sz = self.size
            local = np.array(
                [
                    [-sx / 2, -sy / 2, 0],
                    [sx / 2, -sy / 2, 0],
                    [sx / 2, sy / 2, 0],
                    [-sx / 2, sy / 2, 0],
                    [-sx / 2, -sy / 2, sz],
                    [sx / 2, -sy / 2, sz],
                    [sx / 2, sy / 2, sz],
                    [-sx / 2, sy / 2, sz],
                ]
            )
            self._vertices = local @ self.T_world[:3, :3].T + self.T_world[:3, 3]
        return self._vertices


@dataclass
class Cylinder:
    """An upright (local z) cylinder of radius ``radius`` and height ``height`` (m)."""

    T_world: np.ndarray
    radius: float
    height: float
    colour: tuple[float, float, float]
    instance: int = 0
    segments: int = 24  # mantle segments over the visible half


@dataclass
class Plate:
    """A one-sided rectangle facing local +z, with an optional RGB uint8 texture."""

    T_world: np.ndarray
    size: tuple[float, float]
    colour: tuple[float, float, float]
    instance: int = 0
    texture: np.ndarray | None = field(default=None, repr=False)

    def corners(self) -> np.ndarray:
        """World corners (4, 3) in texture order: top-left, top-right, bottom-right, bottom-left."""
        sx, sy = self.size
        local = np.array(
            [[-sx / 2, sy / 2, 0], [sx / 2, sy / 2, 0], [sx / 2, -sy / 2, 0], [-sx / 2, -sy / 2, 0]]
        )
        return local @ self.T_world[:3, :3].T + self.T_world[:3, 3]


Primitive = Box | Cylinder | Plate


@dataclass
class Face:
    """A planar convex polygon (world vertices, counter-clockwise seen from outside)."""

    vertices: np.ndarray  # (k, 3) world
    normal: np.ndarray  # (3,) outward unit normal, world
    colour: tuple[float, float, float]
    instance: int
    texture: np.ndarray | None = None  # only for a Plate: corners are the texture corners


def faces_of(prim: Primitive, eye: np.ndarray, focal: float | None = None) -> list[Face]:
    """The faces of ``prim`` that face the camera centre ``eye`` (world, m).

    ``focal`` (px) lets a cylinder choose its mantle segments from its size in the
    image: the chord's sagitta r (1 - cos(dphi/2)) stays under 0.25 px.
    """
    if isinstance(prim, Box):
        return _box_faces(prim, eye)
    if isinstance(prim, Cylinder):
        return _cylinder_faces(prim, eye, focal)
    if isinstance(prim, Plate):
        n = prim.T_world[:3, 2]
        if float(n @ (eye - prim.T_world[:3, 3])) <= 0:
            return []
        return [Face(prim.corners(), n, prim.colour, prim.instance, prim.texture)]
    raise TypeError(f"not a primitive: {type(prim).__name__}")


def _box_faces(box: Box, eye: np.ndarray) -> list[Face]:
    V = box.vertices()
    R = box.T_world[:3, :3]
    normals = BOX_NORMALS @ R.T
    out = []
    for k, idx in enumerate(BOX_FACES):
        v0 = V[idx[0]]
        if float(normals[k] @ (eye - v0)) > 0:
            out.append(Face(V[list(idx)], normals[k], box.colour, box.instance))
    return out


def _mantle_segments(cyl: Cylinder, distance: float, focal: float | None) -> int:
    """Segments over the visible half of the mantle: at most ``cyl.segments``, at least 4."""
    if focal is None:
        return max(4, int(cyl.segments))
    r_px = focal * cyl.radius / max(distance, 1e-6)
    if r_px <= 0.25:
        return 4
    half_step = np.arccos(1.0 - 0.25 / r_px)
    return int(np.clip(np.ceil(np.pi / (2.0 * half_step)), 4, max(4, cyl.segments)))


def _cylinder_faces(cyl: Cylinder, eye: np.ndarray, focal: float | None = None) -> list[Face]:
    T = cyl.T_world
    R = T[:3, :3]
    e = R.T @ (eye - T[:3, 3])  # camera centre in the cylinder frame
    r, h = cyl.radius, cyl.height
    rho = float(np.hypot(e[0], e[1]))
    m = _mantle_segments(cyl, float(np.linalg.norm(e)), focal)
    if rho > r * (1 + 1e-9):
        phi = float(np.arctan2(e[1], e[0]))
        alpha = float(np.arccos(r / rho))  # tangent points at phi +- alpha
        front = np.linspace(phi - alpha, phi + alpha, m + 1)
        back = np.linspace(phi + alpha, phi - alpha + 2 * np.pi, m + 1)[1:-1]
        ring = np.concatenate([front, back])
        i0 = np.arange(m)
        i1 = i0 + 1
    else:  # camera within the radius: uniform tessellation, cull per face
        ring = np.linspace(0.0, 2 * np.pi, 2 * m, endpoint=False)
        i0 = np.arange(len(ring))
        i1 = (i0 + 1) % len(ring)
    c, s = np.cos(ring), np.sin(ring)
    bottom = np.stack([r * c, r * s, np.zeros_like(c)], axis=1) @ R.T + T[:3, 3]
    top = bottom + h * R[:, 2]
    mid = ring[i0] + 0.5 * np.mod(ring[i1] - ring[i0], 2 * np.pi)
    normals = np.stack([np.cos(mid), np.sin(mid), np.zeros_like(mid)], axis=1) @ R.T
    quads = np.stack([bottom[i0], bottom[i1], top[i1], top[i0]], axis=1)  # (m, 4, 3)
    facing = np.einsum("ij,ij->i", normals, eye - bottom[i0]) > 0
    faces = [Face(quads[k], normals[k], cyl.colour, cyl.instance) for k in np.flatnonzero(facing)]
    if e[2] > h:
        faces.append(Face(top, R[:, 2].copy(), cyl.colour, cyl.instance))
    elif e[2] < 0:
        faces.append(Face(bottom[::-1].copy(), -R[:, 2], cyl.colour, cyl.instance))
    return faces


def primitive_points(prim: Primitive) -> np.ndarray:
    """Bounding points of a primitive in world coordinates (for culling; cached)."""
    cached = getattr(prim, "_bounds", None)
    if cached is not None:
        return cached
    pts = _bounding_points(prim)
    object.__setattr__(prim, "_bounds", pts)
    return pts


def _bounding_points(prim: Primitive) -> np.ndarray:
    if isinstance(prim, Box):
        return prim.vertices()
    if isinstance(prim, Plate):
        return prim.corners()
    r, h = prim.radius, prim.height
    local = np.array([[x, y, z] for x in (-r, r) for y in (-r, r) for z in (0.0, h)])
    return local @ prim.T_world[:3, :3].T + prim.T_world[:3, 3]
