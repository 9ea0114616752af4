"""A randomized world for ``detservo data synth`` (domain randomization: Tobin et al.
2017, Tremblay et al. 2018): the RCLL scene of :func:`detservo.scene.sampling.sample_scene`
plus labelled generic shapes, unlabelled distractors, random textures on every
surface, random lights, backgrounds and cameras.

The draw order per image: the camera's intrinsics (:func:`sample_intrinsics`),
the RCLL scene and its aimed view, then optionally a free view, the supports and
distractors, the shapes, the surfaces, the lights and the background, all from the
one generator passed in (the same state gives the same scene).

Labelled generic classes (:data:`GENERIC_CLASSES`, class ids after the RCLL ones),
each one convex solid so that the label rules of :mod:`detservo.scene.labels` hold:

- ``ball``: a sphere of radius r, resting on the floor or a table top;
- ``box``: a cuboid (sx, sy, sz), turned about the vertical;
- ``cylinder``: radius r, height h, upright or lying on its side;
- ``post``: a tall thin cylinder or square prism;
- ``person``: a person-sized capsule (a cylinder between two hemispheres of its radius).

A free view puts the camera at a random point of the field (outside the machines)
at height h, looking along the yaw psi with tilt tau (negative: down) and roll:
optical axis (cos(tau) cos(psi), cos(tau) sin(psi), sin(tau)). Shapes and supports
are placed where the camera sees them: the ray of a random pixel (pinhole model) is
cut with the floor z = 0 (or a table top z = h_t) at a horizontal distance within
``placement_distance`` of the camera.

Lights: k in ``count`` lights, each from elevation e and azimuth a, direction
(cos(e) cos(a), cos(e) sin(a), sin(e)), colour I (1 + t), I the intensity, t a
per-channel tint in [-tint, tint]; the ambient term a_0 (1 + t_0) likewise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from detservo.geometry.camera import Camera
from detservo.geometry.transforms import look_at, make_T, rot_z
from detservo.scene import world as W
from detservo.scene.effects import random_background
from detservo.scene.layout import Layout
from detservo.scene.primitives import Box, Cylinder, Plate, Sphere, primitive_points
from detservo.scene.render import RenderSettings
from detservo.scene.sampling import (
    SampledScene,
    SceneConfig,
    ViewConfig,
    _inside_machine,
    sample_scene,
)
from detservo.scene.surfaces import KINDS, Surface, surface_image

GENERIC_CLASSES = ("ball", "box", "cylinder", "post", "person")
"""The labelled generic shapes, in class-id order after :data:`~detservo.scene.world.LABEL_CLASSES`."""

RANDOMIZED_CLASSES = W.LABEL_CLASSES + GENERIC_CLASSES


def _range(name: str, r, lo: float = -math.inf, hi: float = math.inf) -> None:
    if not (lo <= r[0] <= r[1] <= hi):
        raise ValueError(
            f"{name}: expected [min, max] with {lo} <= min <= max <= {hi}, got {list(r)}"
        )


def _probability(name: str, p: float) -> None:
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"{name} must lie in [0, 1], got {p}")


def _weights(name: str, weights: dict[str, float], known: tuple[str, ...]) -> None:
    unknown = sorted(set(weights) - set(known))
    if unknown:
        raise ValueError(f"{name}: unknown name(s) {unknown} ({', '.join(known)})")
    if not weights or min(weights.values()) < 0 or sum(weights.values()) <= 0:
        raise ValueError(f"{name}: non-negative weights with a positive sum")


@dataclass(frozen=True)
class CameraRandomization:
    """Frames (width, height px), the lens and free views (module doc)."""

    frames: tuple[tuple[int, int], ...] = ((640, 480), (480, 640), (800, 608), (608, 800))
    fov: tuple[float, float] = (0.9, 1.6)  # rad, across the longer image side
    principal_offset: float = 0.03  # cx, cy off the centre, fraction of the side
    distortion_probability: float = 0.5
    k1: tuple[float, float] = (-0.3, 0.1)
    k2: tuple[float, float] = (-0.05, 0.08)
    free_view_probability: float = 0.35
    height: tuple[float, float] = (0.2, 1.8)  # m, free views
    tilt: tuple[float, float] = (-0.9, 0.2)  # rad, free views (negative: looking down)
    roll: float = 0.35  # rad, free views

    def __post_init__(self):
        if not self.frames or any(w < 16 or h < 16 or w > 4096 or h > 4096 for w, h in self.frames):
            raise ValueError("frames: name at least one [width, height], each side 16..4096 px")
        _range("fov", self.fov, 0.1, 2.8)
        _probability("principal_offset", self.principal_offset)
        _probability("distortion_probability", self.distortion_probability)
        _range("k1", self.k1, -0.6, 0.6)
        _range("k2", self.k2, -0.3, 0.3)
        _probability("free_view_probability", self.free_view_probability)
        _range("height", self.height, 0.05, 5.0)
        _range("tilt", self.tilt, -1.5, 1.5)
        _range("roll", (0.0, self.roll), 0.0, math.pi)


@dataclass(frozen=True)
class ShapesConfig:
    """The labelled generic shapes: count, class weights and sizes (m)."""

    count: tuple[int, int] = (2, 7)
    classes: dict[str, float] = field(
        default_factory=lambda: {
            "ball": 1.0,
            "box": 1.0,
            "cylinder": 1.0,
            "post": 0.7,
            "person": 0.5,
        }
    )
    ball_radius: tuple[float, float] = (0.03, 0.25)
    box_size: tuple[float, float] = (0.05, 0.6)
    cylinder_radius: tuple[float, float] = (0.04, 0.25)  # over the machines' stock cylinders
    cylinder_height: tuple[float, float] = (0.08, 0.8)
    lying_probability: float = 0.3  # a cylinder on its side
    post_radius: tuple[float, float] = (0.015, 0.06)
    post_height: tuple[float, float] = (1.0, 2.2)  # over the tables' legs
    person_radius: tuple[float, float] = (0.17, 0.28)
    person_height: tuple[float, float] = (1.5, 1.95)
    on_table_probability: float = 0.3
    placement_distance: tuple[float, float] = (0.6, 7.0)  # m, horizontal, from the camera

    def __post_init__(self):
        _range("count", self.count, 0, 100)
        _weights("classes", self.classes, GENERIC_CLASSES)
        for name in (
            "ball_radius", "box_size", "cylinder_radius", "cylinder_height", "post_radius",
            "post_height", "person_radius", "person_height", "placement_distance",
        ):  # fmt: skip
            _range(name, getattr(self, name), 1e-3, 20.0)
        if self.person_height[0] <= 2 * self.person_radius[1]:
            raise ValueError(
                "person_height: the shortest person must exceed twice the widest radius"
            )
        _probability("lying_probability", self.lying_probability)
        _probability("on_table_probability", self.on_table_probability)


@dataclass(frozen=True)
class DistractorsConfig:
    """Unlabelled clutter: clusters of tilted primitives, tables (supports), panels, rugs."""

    count: tuple[int, int] = (2, 8)
    kinds: dict[str, float] = field(
        default_factory=lambda: {"cluster": 1.0, "table": 0.6, "panel": 0.6, "rug": 0.4}
    )
    size: tuple[float, float] = (0.05, 0.5)  # m, parts of a cluster
    tables: tuple[int, int] = (0, 2)  # tables in view, beside those drawn as distractors

    def __post_init__(self):
        _range("count", self.count, 0, 100)
        _weights("kinds", self.kinds, ("cluster", "table", "panel", "rug"))
        _range("size", self.size, 1e-3, 5.0)
        _range("tables", self.tables, 0, 20)


@dataclass(frozen=True)
class SurfacesConfig:
    """Textures: the kind weights, cell size (m, log-uniform), an optional photo folder."""

    probability: float = 0.85  # a primitive gets a random surface, else keeps its colour
    kinds: dict[str, float] = field(
        default_factory=lambda: {
            "flat": 1.0,
            "checker": 0.6,
            "stripes": 0.6,
            "noise": 1.0,
            "photo": 1.0,
        }
    )
    scale: tuple[float, float] = (0.01, 0.6)
    folder: Path | None = None  # photos (jpg, png, ...); without it "photo" is never drawn

    def __post_init__(self):
        _probability("probability", self.probability)
        _weights("kinds", self.kinds, KINDS)
        _range("scale", self.scale, 1e-4, 100.0)


@dataclass(frozen=True)
class LightsConfig:
    count: tuple[int, int] = (1, 4)
    elevation: tuple[float, float] = (0.15, 1.5)  # rad
    intensity: tuple[float, float] = (0.2, 0.9)
    tint: float = 0.35
    ambient: tuple[float, float] = (0.1, 0.6)

    def __post_init__(self):
        _range("count", self.count, 1, 16)
        _range("elevation", self.elevation, -math.pi / 2, math.pi / 2)
        _range("intensity", self.intensity, 0.0, 10.0)
        _probability("tint", self.tint)
        _range("ambient", self.ambient, 0.0, 10.0)


@dataclass(frozen=True)
class BackgroundConfig:
    """Pixels behind everything: a photo, a procedural surface or a cluttered backdrop."""

    kinds: dict[str, float] = field(
        default_factory=lambda: {"photo": 1.0, "surface": 1.0, "backdrop": 1.0}
    )

    def __post_init__(self):
        _weights("kinds", self.kinds, ("photo", "surface", "backdrop"))


@dataclass(frozen=True)
class RandomizeConfig:
    """The ``randomize`` block of a ``data synth`` config (strict keys; module doc)."""

    camera: CameraRandomization = field(default_factory=CameraRandomization)
    shapes: ShapesConfig = field(default_factory=ShapesConfig)
    distractors: DistractorsConfig = field(default_factory=DistractorsConfig)
    textures: SurfacesConfig = field(default_factory=SurfacesConfig)
    lights: LightsConfig = field(default_factory=LightsConfig)
    background: BackgroundConfig = field(default_factory=BackgroundConfig)


def _pick(rng: np.random.Generator, weights: dict[str, float], exclude=()) -> str:
    names = [k for k in sorted(weights) if k not in exclude and weights[k] > 0]
    p = np.array([weights[k] for k in names], float)
    return names[int(rng.choice(len(names), p=p / p.sum()))]


def _log_uniform(rng, r) -> float:
    return float(np.exp(rng.uniform(np.log(r[0]), np.log(r[1]))))


def sample_intrinsics(rng: np.random.Generator, cfg: CameraRandomization) -> Camera:
    """A camera: frame, fx = fy = (longer side / 2) / tan(fov / 2), principal point near
    the centre, distortion (k1, k2) with ``distortion_probability``."""
    w, h = cfg.frames[int(rng.integers(len(cfg.frames)))]
    fov = float(rng.uniform(*cfg.fov))
    f = 0.5 * max(w, h) / math.tan(fov / 2)
    cx = w / 2 + float(rng.uniform(-1, 1)) * cfg.principal_offset * w
    cy = h / 2 + float(rng.uniform(-1, 1)) * cfg.principal_offset * h
    dist = (0.0, 0.0, 0.0, 0.0, 0.0)
    if rng.random() < cfg.distortion_probability:
        corner = math.hypot(max(cx, w - cx), max(cy, h - cy)) / f
        for _ in range(10):
            k1, k2 = float(rng.uniform(*cfg.k1)), float(rng.uniform(*cfg.k2))
            if radial_distortion_ok(k1, k2, corner):
                dist = (k1, k2, 0.0, 0.0, 0.0)
                break
    return Camera(int(w), int(h), f, f, cx, cy, dist)


DISTORTION_STEP = 2
"""Grid step (px) of the lens map of a randomized camera (bilinear in between: under
0.02 px off the exact map for the drawn lenses; labels follow the map used)."""

MAX_UNDISTORTED_STRETCH = 1.6
"""Most an image corner's undistorted radius may exceed its distorted one (canvas size)."""


def radial_distortion_ok(k1: float, k2: float, r_corner: float) -> bool:
    """True when r_d = r (1 + k1 r^2 + k2 r^4) rises monotonically from 0 up to the image
    corner's distorted radius ``r_corner`` (normalised), reaching it at an undistorted
    radius within :data:`MAX_UNDISTORTED_STRETCH` x ``r_corner``: the lens map is then
    invertible over the image and the undistorted canvas stays bounded."""
    r = np.linspace(0.0, MAX_UNDISTORTED_STRETCH * r_corner, 512)
    rd = r * (1 + k1 * r**2 + k2 * r**4)
    rising = np.diff(rd) > 0
    if not rising.all():
        rd = rd[: int(np.argmin(rising)) + 1]
    return bool(rd.max() >= r_corner and rd.min() >= 0)


def _free_pose(rng, cfg: CameraRandomization, layout: Layout, machine_poses) -> np.ndarray | None:
    f = layout.field
    for _ in range(30):
        x = float(rng.uniform(f.x[0] + 0.2, f.x[1] - 0.2))
        y = float(rng.uniform(f.y[0] + 0.2, f.y[1] - 0.2))
        if _inside_machine(np.array([x, y]), machine_poses, 0.15):
            continue
        z = float(rng.uniform(*cfg.height))
        psi = float(rng.uniform(-np.pi, np.pi))
        tau = float(rng.uniform(*cfg.tilt))
        roll = float(rng.uniform(-cfg.roll, cfg.roll))
        eye = np.array([x, y, z])
        axis = np.array([np.cos(tau) * np.cos(psi), np.cos(tau) * np.sin(psi), np.sin(tau)])
        return look_at(eye, eye + axis, roll=roll)
    return None


class _Placer:
    """Points the camera sees on the floor or on a table top (module doc)."""

    def __init__(self, rng, camera: Camera, layout: Layout, machine_poses, distance):
        self.rng, self.camera, self.distance = rng, camera, distance
        self.field = layout.field
        self.machine_poses = machine_poses
        self.tables: list[tuple[np.ndarray, tuple[float, float], float]] = []  # T, (sx, sy), top
        # footprints (centre (x, y), radius), the camera's own first: nothing stands on it
        self.claimed: list[tuple[np.ndarray, float]] = [(camera.position[:2].copy(), 0.3)]

    def floor_point(self, clearance: float, claim: bool = True) -> np.ndarray | None:
        """A floor point (x, y, 0) in view, ``clearance`` m from machines, inside the field
        and outside the footprints claimed so far (discs); ``claim`` adds its own disc of
        radius ``clearance``, so solids placed there do not run into each other."""
        cam, rng = self.camera, self.rng
        R, eye = cam.T_world_camera[:3, :3], cam.position
        f = self.field
        for _ in range(20):
            u = rng.uniform(0, cam.width)
            v = rng.uniform(0, cam.height)
            d = R @ np.array([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy, 1.0])
            if d[2] >= -1e-6:
                continue
            q = eye - (eye[2] / d[2]) * d
            r = math.hypot(q[0] - eye[0], q[1] - eye[1])
            inside = f.x[0] + clearance < q[0] < f.x[1] - clearance and (
                f.y[0] + clearance < q[1] < f.y[1] - clearance
            )
            free = all(math.dist(q[:2], c) > clearance + rc for c, rc in self.claimed)
            if (
                self.distance[0] <= r <= self.distance[1]
                and inside
                and free
                and not _inside_machine(q[:2], self.machine_poses, clearance)
            ):
                if claim:
                    self.claimed.append((q[:2].copy(), clearance))
                return np.array([q[0], q[1], 0.0])
        return None

    def table_point(self, footprint: float) -> np.ndarray | None:
        """A point on a table top with ``footprint`` m of margin to its edges."""
        if not self.tables:
            return None
        T, (sx, sy), top = self.tables[int(self.rng.integers(len(self.tables)))]
        if sx <= 2 * footprint or sy <= 2 * footprint:
            return None
        x = self.rng.uniform(-sx / 2 + footprint, sx / 2 - footprint)
        y = self.rng.uniform(-sy / 2 + footprint, sy / 2 - footprint)
        return (T @ np.array([x, y, top, 1.0]))[:3]


def _colour(rng) -> tuple[float, float, float]:
    return tuple(float(c) for c in rng.uniform(0.03, 0.97, 3))


def _add_table(world, placer: _Placer, rng, name: str) -> None:
    sx, sy = float(rng.uniform(0.4, 1.4)), float(rng.uniform(0.35, 0.8))
    top = float(rng.uniform(0.35, 0.95))
    q = placer.floor_point(max(sx, sy) / 2 + 0.05)
    if q is None:
        return
    T = make_T(rot_z(float(rng.uniform(-np.pi, np.pi))), q)
    slab, leg = 0.03, float(rng.uniform(0.03, 0.07))
    c = _colour(rng)
    parts = [Box(T @ make_T(t=(0, 0, top - slab)), (sx, sy, slab), c)]
    for ex in (-1, 1):
        for ey in (-1, 1):
            at = (ex * (sx / 2 - leg / 2), ey * (sy / 2 - leg / 2), 0.0)
            parts.append(Box(T @ make_T(t=at), (leg, leg, top - slab), c))
    world.add("distractor", name, T, (sx, sy, top), parts)
    placer.tables.append((T, (sx, sy), top))


def _add_distractor(world, placer: _Placer, rng, cfg: DistractorsConfig, camera, name) -> None:
    kind = _pick(rng, cfg.kinds)
    if kind == "table":
        _add_table(world, placer, rng, f"{name}:table")
        return
    if kind == "panel":  # an upright plate facing the camera: a poster, a door, a partition
        q = placer.floor_point(0.1, claim=False)
        if q is None:
            return
        sx, sy = float(rng.uniform(0.3, 3.0)), float(rng.uniform(0.3, 2.5))
        lift = float(rng.uniform(0.0, 0.8))
        eye = camera.position
        yaw = math.atan2(eye[1] - q[1], eye[0] - q[0]) + float(rng.uniform(-0.6, 0.6))
        R = rot_z(yaw) @ np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        T = make_T(R, q + np.array([0.0, 0.0, lift + sy / 2]))
        world.add("distractor", name, T, (sx, sy, 0.0), [Plate(T, (sx, sy), _colour(rng))])
        return
    if kind == "rug":
        q = placer.floor_point(0.1, claim=False)
        if q is None:
            return
        sx, sy = float(rng.uniform(0.3, 2.5)), float(rng.uniform(0.3, 2.5))
        T = make_T(rot_z(float(rng.uniform(-np.pi, np.pi))), q + np.array([0, 0, 0.002]))
        world.add("distractor", name, T, (sx, sy, 0.0), [Plate(T, (sx, sy), _colour(rng))])
        return
    # a cluster: 2-4 tilted boxes and cylinders, overlapping and sunk into the floor (one
    # irregular lump, never a lone upright solid like the labelled shapes)
    q = placer.floor_point(0.3)
    if q is None:
        return
    T0 = make_T(rot_z(float(rng.uniform(-np.pi, np.pi))), q)
    parts = []
    for _ in range(int(rng.integers(2, 5))):
        size = rng.uniform(*cfg.size, 3)
        off = rng.uniform(-0.3, 0.3, 3) * size.max()
        off[2] = -0.25 * size[2]
        T = T0 @ make_T(_random_rotation(rng), tuple(off))
        if rng.random() < 0.6:
            parts.append(Box(T, tuple(float(x) for x in size), _colour(rng)))
        else:
            parts.append(Cylinder(T, float(size[0] / 2), float(size[2]), _colour(rng), segments=16))
    pts = np.concatenate([primitive_points(p) for p in parts]) - T0[:3, 3]
    local = pts @ T0[:3, :3]
    extent = local.max(axis=0) - np.minimum(local.min(axis=0), 0.0)
    world.add("distractor", name, T0, tuple(float(e) for e in extent), parts)


def _random_rotation(rng) -> np.ndarray:
    """A uniformly random rotation (the Q factor of a Gaussian matrix, det +1)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def _add_shape(world, placer: _Placer, rng, cfg: ShapesConfig, k: int) -> None:
    cls = _pick(rng, cfg.classes)
    if cls == "ball":
        r = _log_uniform(rng, cfg.ball_radius)
        prims_of = lambda T: [Sphere(T, r, _colour(rng))]  # noqa: E731
        foot, size = r, (2 * r, 2 * r, 2 * r)
    elif cls == "box":
        size = tuple(_log_uniform(rng, cfg.box_size) for _ in range(3))
        prims_of = lambda T: [Box(T, size, _colour(rng))]  # noqa: E731
        foot = 0.5 * math.hypot(size[0], size[1])
    elif cls == "cylinder":
        r = _log_uniform(rng, cfg.cylinder_radius)
        h = _log_uniform(rng, cfg.cylinder_height)
        lying = rng.random() < cfg.lying_probability
        size = (2 * r, 2 * r, h)
        foot = max(r, h / 2) if lying else r

        def prims_of(T, r=r, h=h, lying=lying):
            if lying:  # axis along the world horizontal x of T, resting on the mantle
                R = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
                T = T @ make_T(R, (-h / 2, 0.0, r))
            return [Cylinder(T, r, h, _colour(rng), segments=24)]
    elif cls == "post":
        r = _log_uniform(rng, cfg.post_radius)
        h = float(rng.uniform(*cfg.post_height))
        square = rng.random() < 0.4
        size = (2 * r, 2 * r, h)
        foot = r * 1.5

        def prims_of(T, r=r, h=h, square=square):
            if square:
                return [Box(T, (2 * r, 2 * r, h), _colour(rng))]
            return [Cylinder(T, r, h, _colour(rng), segments=12)]
    else:  # person: a capsule of radius r and total height h
        r = float(rng.uniform(*cfg.person_radius))
        h = float(rng.uniform(*cfg.person_height))
        size = (2 * r, 2 * r, h)
        foot = r

        def prims_of(T, r=r, h=h):
            c = _colour(rng)
            return [
                Sphere(T, r, c),
                Cylinder(T @ make_T(t=(0, 0, r)), r, h - 2 * r, c, segments=24),
                Sphere(T @ make_T(t=(0, 0, h - 2 * r)), r, c),
            ]

    on_table = cls in ("ball", "box", "cylinder") and rng.random() < cfg.on_table_probability
    q = placer.table_point(foot) if on_table else None
    if q is None:
        q = placer.floor_point(foot + 0.05)
    if q is None:
        return
    T = make_T(rot_z(float(rng.uniform(-np.pi, np.pi))), q)
    prims = prims_of(T)
    T_obj = prims[0].T_world if cls == "cylinder" else T
    world.add(cls, f"{cls}{k}", T_obj, size, prims)


def random_surface(rng, cfg: SurfacesConfig, n_photos: int, base_colour=None) -> Surface:
    """A surface drawn from ``cfg``: its kind, two colours, cell size, angle, seed, photo."""
    kind = _pick(rng, cfg.kinds, exclude=() if n_photos else ("photo",))
    c0 = tuple(float(c) for c in rng.uniform(0.02, 0.98, 3))
    if base_colour is not None and rng.random() < 0.3:
        c0 = tuple(float(c) for c in base_colour)
    c1 = tuple(float(c) for c in rng.uniform(0.02, 0.98, 3))
    return Surface(
        kind,
        c0,
        c1,
        scale=_log_uniform(rng, cfg.scale),
        angle=float(rng.uniform(0, np.pi)),
        seed=int(rng.integers(0, 2**31 - 1)),
        photo=int(rng.integers(0, max(1, n_photos))),
    )


def _random_lights(rng, cfg: LightsConfig):
    lights = []
    for _ in range(int(rng.integers(cfg.count[0], cfg.count[1] + 1))):
        e = float(rng.uniform(*cfg.elevation))
        a = float(rng.uniform(-np.pi, np.pi))
        direction = (math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), math.sin(e))
        colour = float(rng.uniform(*cfg.intensity)) * (1 + rng.uniform(-cfg.tint, cfg.tint, 3))
        lights.append((direction, tuple(float(c) for c in colour)))
    ambient = float(rng.uniform(*cfg.ambient))
    ambient_colour = tuple(float(c) for c in 1 + rng.uniform(-cfg.tint, cfg.tint, 3))
    return tuple(lights), ambient, ambient_colour


def _background(rng, cfg: RandomizeConfig, camera: Camera, photos) -> np.ndarray:
    n_photos = 0 if photos is None else len(photos)
    kind = _pick(rng, cfg.background.kinds, exclude=() if n_photos else ("photo",))
    if kind == "photo":
        surface = Surface("photo", (0.0, 0.0, 0.0), photo=int(rng.integers(n_photos)))
        return surface_image(surface, camera.width, camera.height, 1.0, photos)
    if kind == "surface":
        surface = random_surface(
            rng, replace(cfg.textures, kinds={"checker": 1, "stripes": 1, "noise": 2}), 0
        )
        return surface_image(surface, camera.width, camera.height, 1.0 / camera.width, photos)
    return random_background(camera.width, camera.height, rng)


def sample_randomized_scene(
    rng: np.random.Generator,
    layouts: list[Layout],
    scene_cfg: SceneConfig,
    view_cfg: ViewConfig,
    cfg: RandomizeConfig,
    photos: np.ndarray | None = None,
) -> SampledScene:
    """One randomized scene (module doc); labelled kinds :data:`RANDOMIZED_CLASSES`."""
    camera = sample_intrinsics(rng, cfg.camera)
    scene = sample_scene(rng, layouts, camera, scene_cfg, view_cfg)
    world, cam = scene.world, scene.camera
    world.label_classes = RANDOMIZED_CLASSES
    layout = next(lay for lay in layouts if lay.name == scene.meta["layout"])
    machine_poses = [o.T_world_object for o in world.of_kind("machine")]
    free = False
    if rng.random() < cfg.camera.free_view_probability:
        T = _free_pose(rng, cfg.camera, layout, machine_poses)
        if T is not None:
            cam, free = cam.with_pose(T), True
    placer = _Placer(rng, cam, layout, machine_poses, cfg.shapes.placement_distance)
    for k in range(int(rng.integers(cfg.distractors.tables[0], cfg.distractors.tables[1] + 1))):
        _add_table(world, placer, rng, f"table{k}")
    for k in range(int(rng.integers(cfg.distractors.count[0], cfg.distractors.count[1] + 1))):
        _add_distractor(world, placer, rng, cfg.distractors, cam, f"clutter{k}")
    for k in range(int(rng.integers(cfg.shapes.count[0], cfg.shapes.count[1] + 1))):
        _add_shape(world, placer, rng, cfg.shapes, k)
    n_photos = 0 if photos is None else len(photos)
    for prim in world.primitives:
        if isinstance(prim, Plate) and prim.texture is not None:
            continue  # the machines' markers keep their bit patterns
        if rng.random() < cfg.textures.probability:
            prim.surface = random_surface(rng, cfg.textures, n_photos, prim.colour)
    world.version += 1
    lights, ambient, ambient_colour = _random_lights(rng, cfg.lights)
    settings = RenderSettings(
        light=lights[0][0],
        ambient=ambient,
        background=_background(rng, cfg, cam, photos),
        lights=lights,
        ambient_colour=ambient_colour,
        photos=photos,
        distortion_step=DISTORTION_STEP,
    )
    meta = {**scene.meta, "free_view": free}
    return SampledScene(world, cam, settings, meta)
