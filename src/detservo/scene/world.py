"""The synthetic RCLL world: machines (MPS), workpieces, floor and walls.

A :class:`World` is a list of convex primitives grouped into :class:`SceneObject`s;
each object has an instance id (1, 2, ...; 0 is the background), a kind, a pose
``T_world_object`` (frame at the centre of its bottom face, z up) and a size
(sx, sy, sz) in metres. The kinds ``workpiece``, ``conveyor`` and ``slide`` are the
labelled classes (ids 0, 1, 2, the paper's order).

Machine frame (the one the team's robot code places the belt ends in; sizes from the
RCLL rulebook): origin on the floor below the belt centre, x along the belt from the
output face (x = -0.175 m) to the input face (x = +0.175 m), y along the long side
(footprint 0.35 m x 0.70 m), z up. The belt top is at 0.90 m; the belt is 0.030 m wide
between guide rails 0.045 m apart.

Labelled parts, as concrete 3D boxes:

- ``conveyor``: the front end of the belt on one long face, the last 0.03 m of the
  belt (x in [0.145, 0.175] for the input end, mirrored for the output end),
  0.030 m wide (y), from the belt top 0.90 m down to 0.88 m. Its ``facing`` is the
  outward face normal; a camera only gets a label for the end on its own side.
- ``slide`` (ring station only): the outer 0.03 m of the slide's floor, 0.0585 m
  wide between its walls, top at 0.91 m, 0.02 m thick, at y = -0.28 m on the input face.
  It is drawn as a dark end stop (the slide's colour times ``SLIDE_END_SHADE``) so that
  its inner edge, the box's far side, is an edge in the image, as the real slide's end
  plate is; drawn in the slide's own colour it is not, and no detector can place it.
- ``workpiece``: base (40 mm diameter x 25 mm) with optional rings (8 mm each)
  and a cap (4 mm), all the same diameter, so the object is one convex cylinder.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from detservo.geometry.transforms import invert, make_T, planar_pose, rot_z
from detservo.scene.primitives import Box, Cylinder, Plate, Primitive

LABEL_CLASSES = ("workpiece", "conveyor", "slide")
"""The labelled kinds, in class-id order (workpiece = 0, conveyor = 1, slide = 2)."""

# --- machine geometry (metres, machine frame) -------------------------------------------
MPS_LENGTH_X = 0.35  # across the machine, along the belt
MPS_WIDTH_Y = 0.70
BELT_TOP = 0.90
BELT_WIDTH = 0.030
BELT_THICKNESS = 0.02
RAIL_GAP = 0.045  # between the guide rails' inner faces
RAIL_THICKNESS = 0.01
RAIL_TOP = 0.915
CONVEYOR_END_LENGTH = 0.03
CABINET_TOP = 0.86
SHELF_TOP = 0.89
SHELF_OFFSETS = (-0.10, -0.20, -0.30)  # slot centres, y, on the input face
SLIDE_OFFSET = -0.28
SLIDE_TOP = 0.91
SLIDE_WIDTH = 0.0585
SLIDE_FRONT_LENGTH = 0.03
SLIDE_REACH = 0.26  # slide's outer end, x
SLIDE_END_SHADE = 0.3  # the labelled end stop's colour = this x the slide's (no extra draw)

# --- workpieces -------------------------------------------------------------------------
WP_RADIUS = 0.02
BASE_HEIGHT = 0.025
RING_HEIGHT = 0.008
CAP_HEIGHT = 0.004
BELT_PLAY = RAIL_GAP / 2 - WP_RADIUS
"""How far a workpiece on a belt can stand off the belt's centre line, m (2.5 mm)."""

BASE_COLOURS = {
    "red": (0.78, 0.08, 0.07),
    "black": (0.07, 0.07, 0.08),
    "silver": (0.72, 0.73, 0.76),
    "transparent": (0.80, 0.84, 0.86),
}
RING_COLOURS = {
    "blue": (0.08, 0.25, 0.80),
    "green": (0.10, 0.62, 0.20),
    "yellow": (0.95, 0.82, 0.10),
    "orange": (0.98, 0.45, 0.06),
}
CAP_COLOURS = {"black": (0.06, 0.06, 0.07), "grey": (0.50, 0.50, 0.52)}
TEAM_COLOURS = {"cyan": (0.0, 0.68, 0.80), "magenta": (0.80, 0.10, 0.60)}


@dataclass
class SceneObject:
    """A group of primitives with one instance id, a kind, a pose and a size."""

    instance: int
    kind: str
    name: str
    T_world_object: np.ndarray
    size: tuple[float, float, float]
    primitives: list[Primitive] = field(default_factory=list)
    facing: np.ndarray | None = None  # outward normal of the machine face it belongs to

    @property
    def class_id(self) -> int | None:
        return LABEL_CLASSES.index(self.kind) if self.kind in LABEL_CLASSES else None

    def to_record(self) -> dict:
        """The ``object`` field of an annotation: ``{"T_world_object": 4x4, "size": [sx, sy, sz]}``."""
        return {
            "T_world_object": self.T_world_object.tolist(),
            "size": [float(s) for s in self.size],
        }


class World:
    """Scene objects by instance id plus the flat primitive list the renderer draws."""

    def __init__(self, label_classes: tuple[str, ...] = LABEL_CLASSES):
        self.label_classes = tuple(label_classes)  # labelled kinds, in class-id order
        self.objects: dict[int, SceneObject] = {}
        self.primitives: list[Primitive] = []
        self.version = 0  # bumped on every change; the renderer's cached arrays follow it

    def add(self, kind, name, T_world_object, size, primitives, facing=None) -> SceneObject:
        self.version += 1
        inst = len(self.objects) + 1
        for p in primitives:
            p.instance = inst
        obj = SceneObject(
            inst,
            kind,
            name,
            np.asarray(T_world_object, float),
            tuple(size),
            list(primitives),
            facing,
        )
        self.objects[inst] = obj
        self.primitives.extend(primitives)
        return obj

    def move(self, instance: int, T_world_object: np.ndarray) -> None:
        """Move object ``instance`` rigidly to the new pose ``T_world_object``.

        Every primitive gets ``T_new @ T_old^-1 @ T_world_primitive``; the facing
        normal turns with it.
        """
        obj = self.objects[instance]
        T_new = np.asarray(T_world_object, float)
        delta = T_new @ invert(obj.T_world_object)
        for p in obj.primitives:
            p.T_world = delta @ p.T_world
            for cache in ("_vertices", "_bounds"):
                if getattr(p, cache, None) is not None:
                    object.__setattr__(p, cache, None)
        if obj.facing is not None:
            obj.facing = delta[:3, :3] @ obj.facing
        obj.T_world_object = T_new
        self.version += 1

    def labelled_instances(self) -> set[int]:
        return {i for i, o in self.objects.items() if o.kind in self.label_classes}

    def class_id(self, obj: SceneObject) -> int:
        """The class id of a labelled object: its kind's index in ``label_classes``."""
        return self.label_classes.index(obj.kind)

    def of_kind(self, kind: str) -> list[SceneObject]:
        return [o for o in self.objects.values() if o.kind == kind]


def _jitter(colour, rng: np.random.Generator | None, amount: float) -> tuple[float, float, float]:
    c = np.asarray(colour, dtype=float)
    if rng is not None and amount > 0:
        c = c * (1.0 + rng.uniform(-amount, amount)) + rng.uniform(-amount / 2, amount / 2, 3)
    return tuple(np.clip(c, 0.0, 1.0))


def add_workpiece(
    world: World,
    T_world_bottom: np.ndarray,
    base: str = "red",
    rings: tuple[str, ...] = (),
    cap: str | None = None,
    rng: np.random.Generator | None = None,
    colour_variation: float = 0.08,
    name: str = "workpiece",
) -> SceneObject:
    """A workpiece standing at ``T_world_bottom`` (frame at the base's bottom centre)."""
    parts = [
        Cylinder(
            T_world_bottom,
            WP_RADIUS,
            BASE_HEIGHT,
            _jitter(BASE_COLOURS[base], rng, colour_variation),
        )
    ]
    z = BASE_HEIGHT
    for ring in rings:
        T = T_world_bottom @ make_T(t=(0, 0, z))
        parts.append(
            Cylinder(T, WP_RADIUS, RING_HEIGHT, _jitter(RING_COLOURS[ring], rng, colour_variation))
        )
        z += RING_HEIGHT
    if cap is not None:
        T = T_world_bottom @ make_T(t=(0, 0, z))
        parts.append(
            Cylinder(T, WP_RADIUS, CAP_HEIGHT, _jitter(CAP_COLOURS[cap], rng, colour_variation))
        )
        z += CAP_HEIGHT
    return world.add("workpiece", name, T_world_bottom, (2 * WP_RADIUS, 2 * WP_RADIUS, z), parts)


def tag_texture(seed: int, size: int = 64) -> np.ndarray:
    """A fiducial-like marker: white margin, black border, a 5 x 5 bit pattern (RGB uint8)."""
    bits = np.random.default_rng(seed).integers(0, 2, (5, 5)).astype(np.uint8)
    cells = np.zeros((9, 9), np.uint8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = 1  # white margin
    cells[2:7, 2:7] = bits
    img = np.kron(cells, np.ones((size // 9 + 1, size // 9 + 1), np.uint8))[:size, :size]
    return np.repeat((img * 235 + 10)[:, :, None], 3, axis=2)


def machine_input_point(T_world_machine: np.ndarray, side: str = "input") -> np.ndarray:
    """World point on the belt top at the input (x = +0.175) or output (x = -0.175) end."""
    x = MPS_LENGTH_X / 2 if side == "input" else -MPS_LENGTH_X / 2
    return (T_world_machine @ np.array([x, 0.0, BELT_TOP, 1.0]))[:3]


def add_machine(
    world: World,
    name: str,
    mtype: str,
    x: float,
    y: float,
    yaw: float,
    team: str = "cyan",
    rng: np.random.Generator | None = None,
    colour_variation: float = 0.08,
) -> np.ndarray:
    """Add an MPS of type BS, CS, RS, DS or SS at planar pose (x, y, yaw); returns T_world_machine."""
    if mtype not in ("BS", "CS", "RS", "DS", "SS"):
        raise ValueError(f"unknown machine type '{mtype}' (BS, CS, RS, DS, SS)")
    T = planar_pose(x, y, yaw)
    R = T[:3, :3]
    jit = lambda c: _jitter(c, rng, colour_variation)  # noqa: E731

    def at(px, py, pz, yaw_local=0.0):
        return T @ make_T(rot_z(yaw_local), (px, py, pz))

    body = jit((0.56, 0.57, 0.60))
    team_c = jit(TEAM_COLOURS[team])
    rubber = jit((0.09, 0.09, 0.10))
    alu = jit((0.72, 0.73, 0.75))
    dark = jit((0.22, 0.22, 0.24))
    half = MPS_LENGTH_X / 2
    parts: list[Primitive] = [
        Box(at(0, 0, 0), (MPS_LENGTH_X, MPS_WIDTH_Y, CABINET_TOP), body),
        Box(
            at(0, 0, CABINET_TOP),
            (MPS_LENGTH_X, 0.08, BELT_TOP - BELT_THICKNESS - CABINET_TOP),
            dark,
        ),
        Box(
            at(0, 0, BELT_TOP - BELT_THICKNESS),
            (MPS_LENGTH_X - 2 * CONVEYOR_END_LENGTH, BELT_WIDTH, BELT_THICKNESS),
            rubber,
        ),
    ]
    for side in (-1, 1):
        yr = side * (RAIL_GAP / 2 + RAIL_THICKNESS / 2)
        parts.append(
            Box(
                at(0, yr, BELT_TOP - BELT_THICKNESS),
                (MPS_LENGTH_X, RAIL_THICKNESS, RAIL_TOP - BELT_TOP + BELT_THICKNESS),
                alu,
            )
        )
    # a team-coloured band round the cabinet, as plates just in front of its faces
    for k in range(4):
        a = k * np.pi / 2
        n_local = np.array([np.cos(a), np.sin(a), 0.0])
        reach = (MPS_LENGTH_X if k % 2 == 0 else MPS_WIDTH_Y) / 2 + 0.001
        length = MPS_WIDTH_Y if k % 2 == 0 else MPS_LENGTH_X
        R_face = rot_z(a) @ np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
        parts.append(
            Plate(T @ make_T(R_face, n_local * reach + [0, 0, 0.805]), (length, 0.05), team_c)
        )
    # the processing unit above the belt, on two posts, and the signal tower
    parts.append(Box(at(0, 0, 0.99), (0.16, 0.62, 0.13), jit((0.45, 0.46, 0.49))))
    parts.append(Box(at(0, 0, 1.12), (0.17, 0.63, 0.012), team_c))
    for side in (-1, 1):
        parts.append(Box(at(0, side * 0.29, CABINET_TOP), (0.04, 0.04, 0.13), alu))
    parts.append(Cylinder(at(0, 0.24, 1.132), 0.006, 0.05, alu, segments=6))
    for k, c in enumerate(((0.1, 0.75, 0.15), (0.95, 0.8, 0.1), (0.9, 0.1, 0.08))):
        parts.append(Cylinder(at(0, 0.24, 1.18 + 0.045 * k), 0.025, 0.043, jit(c), segments=10))
    # markers beside the belt on both long faces
    R_tag = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])  # local z = +x
    seed = sum(ord(ch) * 31**i for i, ch in enumerate(name)) % (2**31)
    for k, side_yaw in enumerate((0.0, np.pi)):
        Tt = T @ make_T(
            rot_z(side_yaw) @ R_tag, rot_z(side_yaw) @ np.array([half + 0.001, 0.17, 0.62])
        )
        parts.append(Plate(Tt, (0.14, 0.14), (1.0, 1.0, 1.0), texture=tag_texture(seed + k)))
    if mtype == "BS":
        for k, c in enumerate(("red", "black", "silver")):
            parts.append(
                Cylinder(
                    at(-0.03, -0.2 + 0.1 * k, 1.132), 0.024, 0.22, jit(BASE_COLOURS[c]), segments=10
                )
            )
    if mtype == "RS":
        for k, c in enumerate(("blue", "green", "yellow", "orange")):
            parts.append(
                Cylinder(
                    at(0.0, -0.22 + 0.12 * k, 1.132), 0.03, 0.06, jit(RING_COLOURS[c]), segments=10
                )
            )
    if mtype == "CS":
        parts.append(Box(at(0.0, 0.0, 1.132), (0.12, 0.14, 0.08), jit((0.3, 0.3, 0.33))))
    world.add("machine", name, T, (MPS_LENGTH_X, MPS_WIDTH_Y, 1.12), parts)

    # the labelled belt ends, one per long face
    for side, label in ((1, "input"), (-1, "output")):
        xc = side * (half - CONVEYOR_END_LENGTH / 2)
        To = at(xc, 0, BELT_TOP - BELT_THICKNESS)
        world.add(
            "conveyor",
            f"{name}:{label}",
            To,
            (CONVEYOR_END_LENGTH, BELT_WIDTH, BELT_THICKNESS),
            [Box(To, (CONVEYOR_END_LENGTH, BELT_WIDTH, BELT_THICKNESS), rubber)],
            facing=R[:, 0] * side,
        )
    if mtype == "CS":
        shelf_c = jit((0.62, 0.63, 0.66))
        y_mid = float(np.mean(SHELF_OFFSETS))
        depth = 0.07
        xs = half + 0.02 - depth / 2
        shelf = [Box(at(xs, y_mid, SHELF_TOP - 0.015), (depth, 0.30, 0.015), shelf_c)]
        for yd in (-0.05, -0.15, -0.25, -0.35):
            shelf.append(Box(at(xs, yd, SHELF_TOP), (depth, 0.006, 0.03), shelf_c))
        world.add(
            "shelf", f"{name}:shelf", at(xs, y_mid, SHELF_TOP - 0.015), (depth, 0.30, 0.045), shelf
        )
    if mtype == "RS":
        slide_c = jit((0.80, 0.82, 0.86))
        inner_len = SLIDE_REACH - half - SLIDE_FRONT_LENGTH + 0.04
        x_in = half - 0.04 + inner_len / 2
        walls = [
            Box(at(x_in, SLIDE_OFFSET, SLIDE_TOP - 0.02), (inner_len, SLIDE_WIDTH, 0.02), slide_c)
        ]
        for side in (-1, 1):
            yw = SLIDE_OFFSET + side * (SLIDE_WIDTH / 2 + 0.004)
            length = SLIDE_REACH - half + 0.04
            walls.append(
                Box(
                    at(half - 0.04 + length / 2, yw, SLIDE_TOP - 0.02),
                    (length, 0.008, 0.05),
                    slide_c,
                )
            )
        world.add(
            "slide-body",
            f"{name}:slide-body",
            at(x_in, SLIDE_OFFSET, SLIDE_TOP - 0.02),
            (inner_len, SLIDE_WIDTH + 0.016, 0.05),
            walls,
        )
        Tf = at(SLIDE_REACH - SLIDE_FRONT_LENGTH / 2, SLIDE_OFFSET, SLIDE_TOP - 0.02)
        end_c = tuple(SLIDE_END_SHADE * np.asarray(slide_c))
        world.add(
            "slide",
            f"{name}:slide",
            Tf,
            (SLIDE_FRONT_LENGTH, SLIDE_WIDTH, 0.02),
            [Box(Tf, (SLIDE_FRONT_LENGTH, SLIDE_WIDTH, 0.02), end_c)],
            facing=R[:, 0].copy(),
        )
    return T


def workpiece_spots(T_world_machine: np.ndarray, mtype: str) -> dict[str, np.ndarray]:
    """Poses (bottom-centre frames) where workpieces stand on a machine: belt ends, shelf slots."""
    half = MPS_LENGTH_X / 2
    spots = {
        "input": T_world_machine @ make_T(t=(half - 0.035, 0, BELT_TOP)),
        "output": T_world_machine @ make_T(t=(-half + 0.035, 0, BELT_TOP)),
    }
    if mtype == "CS":
        for k, yo in enumerate(SHELF_OFFSETS):
            spots[f"shelf{k}"] = T_world_machine @ make_T(t=(half + 0.02 - 0.035, yo, SHELF_TOP))
    return spots


def add_field(
    world: World,
    x_range: tuple[float, float],
    y_range: tuple[float, float],
    wall_height: float = 0.5,
    floor_colour=(0.42, 0.43, 0.45),
    wall_colour=(0.85, 0.85, 0.82),
    rng: np.random.Generator | None = None,
    colour_variation: float = 0.08,
) -> None:
    """Floor (the field plus a margin) and the walls around the field."""
    (x0, x1), (y0, y1) = x_range, y_range
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    margin = 6.0
    floor = Plate(
        make_T(t=(cx, cy, 0.0)),
        (x1 - x0 + 2 * margin, y1 - y0 + 2 * margin),
        _jitter(floor_colour, rng, colour_variation),
    )
    world.add("floor", "floor", floor.T_world, (x1 - x0, y1 - y0, 0.0), [floor])
    if wall_height <= 0:
        return
    wc = _jitter(wall_colour, rng, colour_variation)
    t = 0.02
    walls = [
        Box(make_T(t=(cx, y0 - t / 2, 0)), (x1 - x0 + 2 * t, t, wall_height), wc),
        Box(make_T(t=(cx, y1 + t / 2, 0)), (x1 - x0 + 2 * t, t, wall_height), wc),
        Box(make_T(t=(x0 - t / 2, cy, 0)), (t, y1 - y0, wall_height), wc),
        Box(make_T(t=(x1 + t / 2, cy, 0)), (t, y1 - y0, wall_height), wc),
    ]
    for k, w in enumerate(walls):
        world.add("wall", f"wall{k}", w.T_world, w.size, [w])
