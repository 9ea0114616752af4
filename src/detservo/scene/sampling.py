"""Random RCLL scenes and gripper-camera views, for the synthetic dataset.

A scene is a shipped layout (its machines behind the target), optional extra
machines, workpieces on belts, shelves, slides and the floor, and distractors
(boxes, cylinders, robots). The view is sampled the way the gripper camera
sees its target during a task:

- the target: a workpiece on a belt end or shelf slot, a belt end (conveyor) or a
  slide, on a machine face with outward normal n and tangent t (horizontal);
- the camera centre: c = p + d (cos(beta) n + sin(beta) t) + h_z z, with the
  horizontal distance d (log-uniform), the bearing beta (uniform in +-bearing)
  and the height drawn around belt height;
- the orientation: z axis towards the target, then turned so that the target
  appears at a pixel drawn from the central part of the image, plus a small roll;
  the optical axis stays within ``relative_yaw`` of the inward face normal;
- or, with ``level`` (a camera mounted level, as on the reference robot, whose camera
  rides the gripper's x/y carriages at a fixed height): the optical axis horizontal, its
  yaw ``psi = atan2(d_y, d_x) + atan((u - cx) / fx)`` for the horizontal direction
  ``d`` to the target and a column ``u`` drawn as above, so the target appears in that
  column; its row then follows from the height difference, ``v = cy + fy dz / rho``
  (``dz`` the camera's height above the target, ``rho`` the distance along the axis),
  and the roll is drawn as above.

Everything is drawn from the generator passed in: the same state, the same scene.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from detservo.geometry.camera import Camera
from detservo.geometry.transforms import look_at, make_T, planar_pose, rot_z
from detservo.scene import world as W
from detservo.scene.effects import random_background
from detservo.scene.layout import Layout, build_world
from detservo.scene.primitives import Box, Cylinder
from detservo.scene.render import RenderSettings


@dataclass(frozen=True)
class ViewConfig:
    distance: tuple[float, float] = (0.15, 1.5)  # m, horizontal, log-uniform
    bearing: float = 0.785  # rad, camera position off the face normal
    height: tuple[float, float] = (0.87, 1.02)  # m, camera centre above the floor
    target_region: float = 0.7  # the target appears in the central fraction of the image
    roll: float = 0.05  # rad
    relative_yaw: float = 0.785  # rad, most the optical axis turns away from the face normal
    level: bool = False  # optical axis horizontal (a level-mounted camera), see module doc

    def __post_init__(self):
        if not 0 < self.distance[0] <= self.distance[1]:
            raise ValueError("distance must be [min, max] with 0 < min <= max")
        if not self.height[0] <= self.height[1]:
            raise ValueError("height must be [min, max]")
        if not 0 <= self.target_region <= 1:
            raise ValueError("target_region must lie in [0, 1]")


@dataclass(frozen=True)
class SceneConfig:
    targets: dict[str, float] = field(
        default_factory=lambda: {"workpiece": 0.45, "conveyor": 0.35, "slide": 0.2}
    )
    extra_machines: tuple[int, int] = (0, 3)
    workpiece_probability: float = 0.5  # each belt end / shelf slot / slide holds one
    # each workpiece is a bare base (no ring, no cap) with this probability, else 0-3
    # rings and a cap with probability 0.6; 0 draws no extra random number
    bare_workpiece_probability: float = 0.0
    floor_workpieces: tuple[int, int] = (0, 2)
    distractors: tuple[int, int] = (1, 5)
    robots: tuple[int, int] = (0, 2)
    colour_variation: float = 0.1
    background_probability: float = 0.9  # random backdrop, else a plain colour
    ambient: tuple[float, float] = (0.3, 0.6)

    def __post_init__(self):
        unknown = set(self.targets) - {"workpiece", "conveyor", "slide"}
        if unknown:
            raise ValueError(
                f"unknown target kind(s) {sorted(unknown)} (workpiece, conveyor, slide)"
            )
        if not 0.0 <= self.bare_workpiece_probability <= 1.0:
            raise ValueError("bare_workpiece_probability must lie in [0, 1]")
        if not self.targets or min(self.targets.values()) < 0 or sum(self.targets.values()) <= 0:
            raise ValueError("targets need non-negative weights with a positive sum")
        for name in ("extra_machines", "floor_workpieces", "distractors", "robots"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"{name}: expected [min, max] with 0 <= min <= max")


@dataclass
class SampledScene:
    world: W.World
    camera: Camera
    settings: RenderSettings
    meta: dict


def _random_workpiece(world, T, rng, cv, bare=0.0, name="workpiece"):
    """A random workpiece; a bare base with probability ``bare`` (drawn only when > 0, so
    that ``bare`` = 0 leaves the random stream, and so the scenes, as without the key)."""
    base = str(rng.choice(list(W.BASE_COLOURS)))
    if bare > 0.0 and rng.random() < bare:
        return W.add_workpiece(world, T, base, (), None, rng=rng, colour_variation=cv, name=name)
    n_rings = int(rng.integers(0, 4))
    rings = tuple(str(c) for c in rng.choice(list(W.RING_COLOURS), n_rings))
    cap = str(rng.choice(list(W.CAP_COLOURS))) if rng.random() < 0.6 else None
    return W.add_workpiece(world, T, base, rings, cap, rng=rng, colour_variation=cv, name=name)


def _inside_machine(p_xy, poses, margin) -> bool:
    for T in poses:
        local = T[:3, :3].T @ (np.array([p_xy[0], p_xy[1], 0.0]) - T[:3, 3])
        if (
            abs(local[0]) < W.MPS_LENGTH_X / 2 + margin
            and abs(local[1]) < W.MPS_WIDTH_Y / 2 + margin
        ):
            return True
    return False


def relative_yaw(T_world_camera: np.ndarray, face_normal: np.ndarray) -> float:
    """Angle (rad) in the floor plane between the optical axis and the inward face normal."""
    z = T_world_camera[:3, 2]
    a = np.arctan2(z[1], z[0]) - np.arctan2(-face_normal[1], -face_normal[0])
    return float(abs((a + np.pi) % (2 * np.pi) - np.pi))


def _aim(eye, target, u, v, camera: Camera, roll: float) -> np.ndarray:
    """T_world_camera at ``eye`` that shows ``target`` at pixel (u, v)."""
    T = look_at(eye, target)
    r = np.array([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0])
    r /= np.linalg.norm(r)
    # Q: the smallest rotation taking r onto e_z, so that R_new^T (target - eye) ~ r.
    ez = np.array([0.0, 0.0, 1.0])
    axis = np.cross(r, ez)
    s, c = np.linalg.norm(axis), float(r @ ez)
    if s < 1e-12:
        Q = np.eye(3)
    else:
        k = axis / s
        Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        Q = np.eye(3) + s * Kx + (1 - c) * Kx @ Kx
    R = T[:3, :3] @ Q @ rot_z(roll)
    return make_T(R, eye)


def _level(eye, target, u, camera: Camera, roll: float) -> np.ndarray:
    """T_world_camera at ``eye``, optical axis horizontal, that shows ``target`` in column
    ``u`` (module doc), turned by ``roll`` about its axis."""
    d = np.asarray(target, dtype=float) - np.asarray(eye, dtype=float)
    psi = float(np.arctan2(d[1], d[0]) + np.arctan((u - camera.cx) / camera.fx))
    ahead = np.asarray(eye, dtype=float) + np.array([np.cos(psi), np.sin(psi), 0.0])
    return look_at(eye, ahead, roll=roll)


def sample_scene(
    rng: np.random.Generator,
    layouts: list[Layout],
    camera: Camera,
    scene_cfg: SceneConfig,
    view_cfg: ViewConfig,
    max_tries: int = 50,
) -> SampledScene:
    """One random scene and camera (see module doc)."""
    layout = layouts[int(rng.integers(len(layouts)))]
    cv = scene_cfg.colour_variation
    bare = scene_cfg.bare_workpiece_probability
    world, poses = build_world(layout, rng=rng, colour_variation=cv)
    machines = {m.name: (m.type, poses[m.name]) for m in layout.machines}

    kinds = sorted(scene_cfg.targets)
    weights = np.array([scene_cfg.targets[k] for k in kinds], dtype=float)
    has_rs = any(t == "RS" for t, _ in machines.values())
    if not has_rs and "slide" in kinds:
        weights[kinds.index("slide")] = 0.0
    kind = kinds[int(rng.choice(len(kinds), p=weights / weights.sum()))]
    names = sorted(machines)
    if kind == "slide":
        names = [n for n in names if machines[n][0] == "RS"]
    target_machine = names[int(rng.integers(len(names)))]
    mtype, T_m = machines[target_machine]
    spots_target = W.workpiece_spots(T_m, mtype)
    if kind == "slide":
        side = "input"
    elif kind == "workpiece" and mtype == "CS" and rng.random() < 0.5:
        side = f"shelf{int(rng.integers(3))}"
    else:
        side = "input" if rng.random() < 0.5 else "output"

    # workpieces on every machine's spots, the target's own spot always when it is a workpiece
    for name in sorted(machines):
        mt, Tm = machines[name]
        for spot, T in W.workpiece_spots(Tm, mt).items():
            is_target_spot = name == target_machine and spot == side
            if (
                kind == "workpiece" and is_target_spot
            ) or rng.random() < scene_cfg.workpiece_probability:
                _random_workpiece(world, T, rng, cv, bare)

    n_face = T_m[:3, 0] * (1.0 if side != "output" else -1.0)
    t_face = np.array([-n_face[1], n_face[0], 0.0])
    if kind == "slide":
        p = (T_m @ np.array([W.SLIDE_REACH - 0.015, W.SLIDE_OFFSET, W.SLIDE_TOP, 1.0]))[:3]
    elif side.startswith("shelf") or kind == "workpiece":
        p = spots_target[side][:3, 3] + np.array([0, 0, W.BASE_HEIGHT / 2])
    else:
        p = W.machine_input_point(T_m, side) - n_face * 0.015 - np.array([0, 0, 0.01])

    machine_poses = [T for _, T in machines.values()]
    f = layout.field
    for _ in range(max_tries):
        d = float(np.exp(rng.uniform(*np.log(view_cfg.distance))))
        beta = float(rng.uniform(-view_cfg.bearing, view_cfg.bearing))
        h = float(rng.uniform(*view_cfg.height))
        eye = p + d * (np.cos(beta) * n_face + np.sin(beta) * t_face)
        eye[2] = h
        if (
            not _inside_machine(eye[:2], machine_poses, 0.05)
            and f.x[0] < eye[0] < f.x[1]
            and f.y[0] < eye[1] < f.y[1]
        ):
            break
    region = view_cfg.target_region
    roll = float(rng.uniform(-view_cfg.roll, view_cfg.roll))
    for attempt in range(max_tries):
        shrink = 1.0 - attempt / max_tries  # fall back towards a centred target
        u = camera.cx + rng.uniform(-0.5, 0.5) * region * shrink * camera.width
        v = camera.cy + rng.uniform(-0.5, 0.5) * region * shrink * camera.height
        T_wc = (
            _level(eye, p, u, camera, roll) if view_cfg.level else _aim(eye, p, u, v, camera, roll)
        )
        if relative_yaw(T_wc, n_face) <= view_cfg.relative_yaw:
            break
    cam = camera.with_pose(T_wc)

    # extra machines, away from the camera and the others
    for k in range(int(rng.integers(scene_cfg.extra_machines[0], scene_cfg.extra_machines[1] + 1))):
        for _ in range(20):
            x = float(rng.uniform(f.x[0] + 0.5, f.x[1] - 0.5))
            y = float(rng.uniform(f.y[0] + 0.5, f.y[1] - 0.5))
            far = all(np.hypot(x - T[0, 3], y - T[1, 3]) > 1.2 for T in machine_poses)
            if far and np.hypot(x - eye[0], y - eye[1]) > 1.0:
                mt = str(rng.choice(["BS", "CS", "RS", "DS", "SS"]))
                team = "cyan" if rng.random() < 0.5 else "magenta"
                Tm = W.add_machine(
                    world, f"X{k}", mt, x, y, float(rng.integers(8)) * np.pi / 4, team, rng, cv
                )
                machine_poses.append(Tm)
                for T in W.workpiece_spots(Tm, mt).values():
                    if rng.random() < scene_cfg.workpiece_probability:
                        _random_workpiece(world, T, rng, cv, bare)
                break

    def free_floor_point(min_eye: float):
        for _ in range(20):
            q = eye[:2] + rng.uniform(-2.5, 2.5, 2)
            inside = f.x[0] < q[0] < f.x[1] and f.y[0] < q[1] < f.y[1]
            if (
                inside
                and not _inside_machine(q, machine_poses, 0.3)
                and np.hypot(*(q - eye[:2])) > min_eye
            ):
                return q
        return None

    for _ in range(
        int(rng.integers(scene_cfg.floor_workpieces[0], scene_cfg.floor_workpieces[1] + 1))
    ):
        q = free_floor_point(0.3)
        if q is not None:
            _random_workpiece(world, make_T(t=(q[0], q[1], 0.0)), rng, cv, bare)
    for k in range(int(rng.integers(scene_cfg.robots[0], scene_cfg.robots[1] + 1))):
        q = free_floor_point(0.6)
        if q is not None:
            T = planar_pose(q[0], q[1], float(rng.uniform(-np.pi, np.pi)))
            parts = [
                Cylinder(T, 0.225, 0.32, W._jitter((0.25, 0.25, 0.27), rng, cv), segments=16),
                Box(
                    T @ make_T(t=(0.0, 0.0, 0.32)),
                    (0.08, 0.08, 0.35),
                    W._jitter((0.7, 0.7, 0.72), rng, cv),
                ),
                Cylinder(
                    T @ make_T(t=(0, 0, 0.67)),
                    0.1,
                    0.03,
                    W._jitter((0.1, 0.1, 0.1), rng, cv),
                    segments=12,
                ),
            ]
            world.add("robot", f"robot{k}", T, (0.45, 0.45, 0.7), parts)
    for k in range(int(rng.integers(scene_cfg.distractors[0], scene_cfg.distractors[1] + 1))):
        near = rng.random() < 0.25
        if near:  # a small thing between the camera and the target: a partial occluder
            a = rng.uniform(0.3, 0.8)
            q = eye[:2] + a * (p[:2] - eye[:2]) + rng.normal(0, 0.1, 2)
            z = float(rng.uniform(0.0, 0.8))
        else:
            q = free_floor_point(0.4)
            z = 0.0
        if q is None:
            continue
        colour = tuple(rng.uniform(0.05, 0.95, 3))
        T = make_T(rot_z(float(rng.uniform(-np.pi, np.pi))), (q[0], q[1], z))
        size = tuple(rng.uniform(0.02, 0.12, 3)) if near else tuple(rng.uniform(0.1, 0.6, 3))
        if rng.random() < 0.5:
            prim = Box(T, size, colour)
        else:
            prim = Cylinder(T, size[0] / 2, size[2], colour, segments=12)
        world.add("distractor", f"distractor{k}", T, size, [prim])

    elevation = rng.uniform(0.5, 1.4)
    azimuth = rng.uniform(-np.pi, np.pi)
    light = (
        np.cos(elevation) * np.cos(azimuth),
        np.cos(elevation) * np.sin(azimuth),
        np.sin(elevation),
    )
    if rng.random() < scene_cfg.background_probability:
        background = random_background(cam.width, cam.height, rng)
    else:
        background = tuple(int(c) for c in rng.integers(20, 200, 3))
    settings = RenderSettings(
        light=light, ambient=float(rng.uniform(*scene_cfg.ambient)), background=background
    )
    meta = {
        "layout": layout.name,
        "machine": target_machine,
        "target": kind,
        "side": side,
        "distance": d,
    }
    return SampledScene(world, cam, settings, meta)
