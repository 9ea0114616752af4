"""Convex solid primitives of the synthetic world and their faces seen from a camera.

Every primitive has a pose ``T_world`` whose frame sits at the centre of the
primitive's bottom face, z up (the object frame of the synthetic annotations), a colour
(linear RGB in 0..1) and the instance id of the scene object it belongs to.

- :class:`Box`: x in [-sx/2, sx/2], y in [-sy/2, sy/2], z in [0, sz].
- :class:`Cylinder`: x^2 + y^2 <= r^2, z in [0, h]. Tessellated per view so that
  the two silhouette generators (the lines where view rays graze the mantle) are
  polygon edges: the outline is exact, only the mantle's interior is a polygon.
  Its chords over dphi deviate from the circle by r (1 - cos(dphi/2)); the
  segment count keeps that under 0.4 px in the image (for a workpiece within
  1.5 m, under 1 mm in depth).
- :class:`Plate`: a one-sided rectangle x in [-sx/2, sx/2], y in [-sy/2, sy/2] at
  z = 0, seen from +z, optionally textured: texture column = (x/sx + 1/2) W,
  row = (1/2 - y/sy) H.
- :class:`Sphere`: |x - (0, 0, r)| <= r (resting on its frame's origin). Tessellated
  per view like the cylinder: latitude rings about the axis towards the camera, the
  outermost ring on the tangent circle (angle acos(r / d) from that axis, d the
  centre's distance), so the outline's vertices lie on the true silhouette.

Any primitive may carry a ``surface`` (a :class:`detservo.scene.surfaces.Surface`,
a procedural or photo texture in the primitive's own frame); without one it is
drawn in its flat ``colour``.

:func:`faces_of` turns a primitive into the faces that face the camera, as
``Face`` records holding world-frame vertices and the outward unit normal.
"""

from __future__ import annotations

import math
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
    surface: object | None = field(default=None, repr=False)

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
    segments: int = 20  # at most this many mantle segments over the visible half
    surface: object | None = field(default=None, repr=False)


@dataclass
class Plate:
    """A one-sided rectangle facing local +z, with an optional RGB uint8 texture."""

    T_world: np.ndarray
    size: tuple[float, float]
    colour: tuple[float, float, float]
    instance: int = 0
    texture: np.ndarray | None = field(default=None, repr=False)
    surface: object | None = field(default=None, repr=False)

    def corners(self) -> np.ndarray:
        """World corners (4, 3) in texture order: top-left, top-right, bottom-right, bottom-left."""
        sx, sy = self.size
        local = np.array(
            [[-sx / 2, sy / 2, 0], [sx / 2, sy / 2, 0], [sx / 2, -sy / 2, 0], [-sx / 2, -sy / 2, 0]]
        )
        return local @ self.T_world[:3, :3].T + self.T_world[:3, 3]


@dataclass
class Sphere:
    """A sphere of radius ``radius`` (m) resting on its frame's origin (centre at z = r)."""

    T_world: np.ndarray
    radius: float
    colour: tuple[float, float, float]
    instance: int = 0
    segments: int = 32  # at most this many longitudes round the visible cap
    surface: object | None = field(default=None, repr=False)

    @property
    def centre(self) -> np.ndarray:
        return self.T_world[:3, 3] + self.radius * self.T_world[:3, 2]


Primitive = Box | Cylinder | Plate | Sphere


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
    if isinstance(prim, Sphere):
        return [
            Face(P[k], n[k], prim.colour, prim.instance)
            for P, n in sphere_geometry(prim, eye, focal)
            for k in range(len(P))
        ]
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


SAGITTA_PX = 0.4
"""Largest gap (px) between a mantle chord and the true circle, when a focal length is given."""


def _mantle_segments(cyl: Cylinder, distance: float, focal: float | None) -> int:
    """Segments over the visible half of the mantle: at most ``cyl.segments``, at least 2.

    With the focal length f (px), the radius in the image is r_px = f r / distance
    and a chord over dphi deviates by r_px (1 - cos(dphi/2)); the count keeps that
    under :data:`SAGITTA_PX`.
    """
    return _segments(cyl.radius, cyl.segments, distance, focal)


def _segments(radius: float, most: int, distance: float, focal: float | None) -> int:
    """Chords over half a turn of a circle of ``radius`` at ``distance`` (see above)."""
    if focal is None:
        return max(2, int(most))
    r_px = focal * radius / max(distance, 1e-6)
    if r_px <= SAGITTA_PX:
        return 2
    half_step = math.acos(max(-1.0, 1.0 - SAGITTA_PX / r_px))
    return int(min(max(2, most), max(2, math.ceil(math.pi / (2.0 * half_step)))))


_STEPS = np.arange(256, dtype=float)


def cylinder_geometry(
    cyl: Cylinder, eye: np.ndarray, focal: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
    """The camera-facing faces of a cylinder as arrays (world frame).

    Returns (quads (k, 4, 3), quad normals (k, 3), cap polygon (n, 3) or None,
    cap normal (3,) or None): the mantle segments between the two tangent
    generators, and the top or bottom disc when the camera sees it.
    """
    T = cyl.T_world
    R = T[:3, :3]
    e = R.T @ (eye - T[:3, 3])  # camera centre in the cylinder frame
    r, h = cyl.radius, cyl.height
    rho = math.hypot(e[0], e[1])
    m = _mantle_segments(cyl, math.sqrt(rho * rho + e[2] * e[2]), focal)
    if rho > r * (1 + 1e-9):
        phi = math.atan2(e[1], e[0])
        alpha = math.acos(r / rho)  # tangent points at phi +- alpha
        front = (phi - alpha) + (2 * alpha / m) * _STEPS[: m + 1]
        back = (phi + alpha) + ((2 * math.pi - 2 * alpha) / m) * _STEPS[1:m]
        ring = np.concatenate([front, back])
        i0 = np.arange(m)
        i1 = i0 + 1
        mid = ring[:m] + alpha / m
    else:  # camera within the radius: uniform tessellation, cull per face
        ring = (math.pi / m) * _STEPS[: 2 * m]
        i0 = np.arange(2 * m)
        i1 = (i0 + 1) % (2 * m)
        mid = ring + math.pi / (2 * m)
    c, s = np.cos(ring), np.sin(ring)
    local = np.empty((len(ring), 3))
    local[:, 0] = r * c
    local[:, 1] = r * s
    local[:, 2] = 0.0
    bottom = local @ R.T + T[:3, 3]
    top = bottom + h * R[:, 2]
    nl = np.zeros((len(mid), 3))
    nl[:, 0] = np.cos(mid)
    nl[:, 1] = np.sin(mid)
    normals = nl @ R.T
    if rho <= r * (1 + 1e-9):
        keep = np.einsum("ij,ij->i", normals, eye - bottom[i0]) > 0
        i0, i1, normals = i0[keep], i1[keep], normals[keep]
    quads = np.stack([bottom[i0], bottom[i1], top[i1], top[i0]], axis=1)  # (k, 4, 3)
    if e[2] > h:
        return quads, normals, top, R[:, 2].copy()
    if e[2] < 0:
        return quads, normals, bottom[::-1].copy(), -R[:, 2]
    return quads, normals, None, None


def _cylinder_faces(cyl: Cylinder, eye: np.ndarray, focal: float | None = None) -> list[Face]:
    quads, normals, cap, cap_normal = cylinder_geometry(cyl, eye, focal)
    faces = [Face(quads[k], normals[k], cyl.colour, cyl.instance) for k in range(len(quads))]
    if cap is not None:
        faces.append(Face(cap, cap_normal, cyl.colour, cyl.instance))
    return faces


def sphere_geometry(
    sph: Sphere, eye: np.ndarray, focal: float | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The camera-facing faces of a sphere (world frame), one batch per latitude ring:
    polygons (m, k, 3) and their outward plane normals (m, 3).

    With w the unit vector from the centre c towards the eye at distance d > r, the
    visible cap is the set of points c + r (sin(theta) (cos(phi) a + sin(phi) b)
    + cos(theta) w) with theta <= alpha = acos(r / d), (a, b, w) orthonormal. Rings
    at theta_j = alpha j / n_r (j = 0 the pole) and m longitudes give a triangle fan
    round the pole and isosceles trapezoids (planar) between rings; the last ring
    is the tangent circle, whose image is the outline. m follows the cylinder's
    sagitta rule (twice its half-turn count). Nothing when the eye is inside.
    """
    c = sph.centre
    e = eye - c
    d = float(np.linalg.norm(e))
    r = sph.radius
    if d <= r * (1 + 1e-9):
        return []
    w = e / d
    helper = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    a = np.cross(w, helper)
    a /= np.linalg.norm(a)
    b = np.cross(w, a)
    alpha = math.acos(r / d)
    m = 2 * _segments(r, max(2, sph.segments // 2), d, focal)
    n_r = max(2, min(12, math.ceil(m * alpha / (2 * math.pi)) + 1))
    theta = alpha * np.arange(n_r + 1) / n_r
    phi = 2 * math.pi * np.arange(m) / m
    ring_dir = np.cos(phi)[:, None] * a + np.sin(phi)[:, None] * b  # (m, 3)
    rings = c + r * (np.sin(theta)[:, None, None] * ring_dir + np.cos(theta)[:, None, None] * w)
    nxt = np.roll(np.arange(m), -1)
    out = []
    for j in range(n_r):
        if j == 0:
            P = np.stack([np.broadcast_to(rings[0, 0], (m, 3)), rings[1], rings[1, nxt]], axis=1)
        else:
            P = np.stack([rings[j], rings[j + 1], rings[j + 1, nxt], rings[j, nxt]], axis=1)
        n = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        n *= np.sign(np.einsum("ij,ij->i", n, P.mean(axis=1) - c))[:, None]
        out.append((P, n))
    return out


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
    if isinstance(prim, Sphere):
        r = prim.radius
        local = np.array([[x, y, z] for x in (-r, r) for y in (-r, r) for z in (0.0, 2 * r)])
        return local @ prim.T_world[:3, :3].T + prim.T_world[:3, 3]
    r, h = prim.radius, prim.height
    local = np.array([[x, y, z] for x in (-r, r) for y in (-r, r) for z in (0.0, h)])
    return local @ prim.T_world[:3, :3].T + prim.T_world[:3, 3]
