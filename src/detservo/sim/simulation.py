"""The synthetic kinematic robot: one grasping attempt in the scene world, closed loop.

What is simulated (all seeded, one generator per part derived from the attempt seed):

- **Base**: :class:`~detservo.sim.drive.OmniBase`, the servo's velocity command
  integrated through the drive's own ramps every 20 ms, with slip (true pose) and a
  systematic odometry scale error (odometry pose). Map = odometry frame at the start.
- **Machines**: each stands at its map pose plus its ``map_error`` offset
  (:class:`~detservo.sim.faults.MapError`; none: where the map says). The rendered world,
  the oracle, the workpiece spots, the LiDAR and depth models, collisions and the grasp
  rules use these true poses (``machine_poses``, ``M``); the servo and the open loop are
  given the map pose (``map_poses``, ``M_map``), from which they derive the search pose.
- **Search**: :class:`~detservo.sim.navigation.NavigationStandIn` drives from the
  odometry pose to the goal with arrival scatter; the true pose moves by the same steps.
- **Gripper**: :class:`~detservo.servo.controllers.GripperAxes`, the three stepper axes
  at step resolution, travel-limited; targets are sent when the servo says so.
- **Camera**: on the gripper carriage (:func:`~detservo.servo.kinematics.T_odom_camera`
  at the *true* pose). The true camera is the robot YAML's changed by
  ``SimConfig.camera_error`` (:func:`~detservo.sim.camera_error.true_robot`: intrinsics,
  lens, mount); it renders and the oracle detects with it, while the servo believes the
  YAML. The servo runs every ``control_period_s`` (``dt`` = 0.066 s,
  every second frame of the 30 Hz stream) on the newest frame that has reached it, with
  the odometry of the cycle's instant; frames the servo would drop are not rendered.
- **Latency** ``L`` (``latency_s``: transport plus the detector's own time): a frame
  exposed at ``t_e`` reaches the servo at ``t_e + L``, and the base and the gripper move
  on meanwhile. Frames are exposed once per cycle, ``phase = m dt - L`` after a cycle
  starts (``m = ceil(L / dt)``), so that each arrives at a cycle time, ``m`` cycles
  later; the servo gets it with ``frame_time=t_e``. The first ``m`` cycles have no
  frame (no detections). ``L`` = 0 exposes each frame at its own cycle time.
- **Detector**: ``oracle`` (:class:`~detservo.sim.oracle.OracleDetector`, analytic or
  on the rendered frame) or any ``rgb -> detections`` callable (the exported model).

Grasp rules (simple and stated; ``p`` is the end-effector reference point of
:func:`~detservo.servo.kinematics.end_effector_in_base`, the lowest point of the
gripper, true frame; machine coordinates ``(x_m, y_m)``):

- *pick* succeeds when, as the fingers start closing, ``|p_xy - axis_xy| <= pick_tol_xy``
  (0.010 m) from the workpiece axis and ``bottom - pick_z_below <= p_z <= top``
  (``pick_z_below`` = 0.02 m: the shipped config's "down" pose is clamped at z travel 0,
  which puts ``p`` 7 mm under the workpiece's bottom). The workpiece is then held:
  its pose follows ``p`` and the oracle stops reporting it.
- *put* succeeds when, as the fingers open, the held workpiece's centre ``p_xy`` is
  within the surface's bounds (belt end: ``L - 0.06 <= s x_m <= L - r + 0.005``,
  ``|y_m| <= 0.01``; slide: ``0.15 <= x_m <= 0.245``, ``|y_m - o_slide| <= 0.012``;
  L = 0.175 m, r = 0.02 m, s = +1 input / -1 output) and its bottom (``p_z +
  held_bottom_above_p``, 7 mm, where a pick holds it) is between 5 mm below and 40 mm
  above the surface.
- *collision*: the base disc (radius 0.225 m) overlaps a machine footprint while the
  servo drives (Search is left out: the navigation stand-in draws straight lines
  through anything, a real planner would not), or ``p`` is inside a machine's
  footprint lower than ``belt_top - 0.02`` m. A collision ends the attempt as a failure.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from detservo.errors import DetservoError
from detservo.geometry.camera import Camera
from detservo.geometry.planar import Pose2, compose, relative, wrap_angle
from detservo.geometry.transforms import invert, make_T, planar_pose
from detservo.scene.layout import Layout, build_world, load_layout
from detservo.scene.world import (
    BELT_PLAY,
    BELT_TOP,
    MPS_LENGTH_X,
    MPS_WIDTH_Y,
    SLIDE_OFFSET,
    SLIDE_TOP,
    WP_RADIUS,
    add_workpiece,
    workpiece_spots,
)
from detservo.servo.api import RCLL_CLASSES, VisualServo
from detservo.servo.collision import base_clearance
from detservo.servo.controllers import GripperAxes
from detservo.servo.kinematics import T_base_camera, T_odom_camera, end_effector_in_base
from detservo.servo.robot import RobotConfig, load_robot
from detservo.servo.targets import (
    MachineGeometry,
    Task,
    base_target,
    gripper_target,
    interface_in_machine,
)
from detservo.sim.camera_error import true_robot
from detservo.sim.drive import DriveNoise, OmniBase
from detservo.sim.faults import CameraError, ImageFaults, MapError
from detservo.sim.navigation import NavConfig, NavigationStandIn
from detservo.sim.oracle import OracleConfig, OracleDetector

SHELF_SPOT = {"shelf-left": "shelf2", "shelf-middle": "shelf1", "shelf-right": "shelf0"}


@dataclass(frozen=True)
class GraspRules:
    """The stated grasp/put/collision rules of the module docstring (m)."""

    pick_tol_xy: float = 0.010
    pick_z_below: float = 0.020
    held_bottom_above_p: float = 0.007
    put_below: float = 0.005
    put_above: float = 0.040
    gripper_floor_below_belt: float = 0.02


@dataclass(frozen=True)
class SimConfig:
    """One attempt's world: noise of base, navigation, placement and oracle; time limit."""

    t_max: float = 90.0  # s
    slip: float = 0.0  # 1, per-axis relative slip (std)
    odom_scale: tuple[float, float, float] = (0.01, 0.01, 0.01)  # 1, odometry scale error
    nav: NavConfig = field(default_factory=NavConfig)
    placement_sigma: float = 0.005  # m, workpiece placement scatter per axis (belt: y clipped)
    oracle: OracleConfig = field(default_factory=OracleConfig)
    render: bool = False  # oracle on rendered frames (and frames for video)
    rules: GraspRules = field(default_factory=GraspRules)
    latency_s: float = 0.0  # s, frame exposure to its detections reaching the servo
    latency_compensation: bool = True  # the servo triangulates with the exposure's pose
    camera_error: CameraError = field(default_factory=CameraError)  # true vs believed camera
    image: ImageFaults = field(default_factory=ImageFaults)  # how the camera spoils frames
    map_error: MapError = field(default_factory=MapError)  # true machine poses vs the map

    def __post_init__(self):
        if not (math.isfinite(self.latency_s) and self.latency_s >= 0):
            raise DetservoError(f"latency must be >= 0 s, got {self.latency_s}")


@dataclass
class Cycle:
    """One control cycle of the trace (true frame unless named odom)."""

    t: float
    state: str
    step: str | None
    pose: tuple[float, float, float]
    odom: tuple[float, float, float]
    gripper: np.ndarray
    gripper_target: np.ndarray | None
    base_velocity: np.ndarray
    base_error: np.ndarray  # true base pose vs true base target, target frame (x, y, yaw)
    gripper_error: np.ndarray  # true end effector vs true gripper target, base frame
    detections: int
    measured: bool


@dataclass
class SimResult:
    success: bool
    outcome: str
    time_s: float
    task: str
    start: int | None
    transitions: list[dict]
    trace: list[Cycle]
    grasp_error_m: float
    min_clearance_m: float
    method: str

    def to_json(self) -> dict:
        """The sim log: ``{"success", "time_s", "task", "start", "transitions"}`` plus details."""
        return {
            "success": self.success,
            "time_s": self.time_s,
            "task": self.task,
            "start": self.start,
            "transitions": self.transitions,
            "outcome": self.outcome,
            "method": self.method,
            "grasp_error_m": self.grasp_error_m,
            "min_clearance_m": self.min_clearance_m,
            "trace": [
                {
                    "t": c.t,
                    "state": c.state,
                    "step": c.step,
                    "pose": list(c.pose),
                    "odom": list(c.odom),
                    "gripper": c.gripper.tolist(),
                    "base_velocity": c.base_velocity.tolist(),
                    "base_error": c.base_error.tolist(),
                    "gripper_error": c.gripper_error.tolist(),
                    "detections": c.detections,
                    "measured": c.measured,
                }
                for c in self.trace
            ],
        }


FrameSink = Callable[[np.ndarray, list, object], None]


class Simulation:
    """One attempt of ``task`` from ``start_pose`` in ``layout``.

    ``detector``: ``"oracle"`` or a callable ``rgb -> detections`` (rendering is then on).
    ``method``: ``"vs"`` (:class:`VisualServo`) or ``"open-loop"``
    (:class:`~detservo.sim.openloop.OpenLoopGrasp`). ``frame_sink(rgb, dets, out)`` gets
    every rendered frame (for video).
    """

    def __init__(
        self,
        task: Task | str,
        start_pose: Pose2,
        layout: Layout | str = "paper-evaluation",
        robot: RobotConfig | None = None,
        cfg: SimConfig | None = None,
        seed: int = 0,
        detector: str | Callable = "oracle",
        method: str = "vs",
        start_index: int | None = None,
        frame_sink: FrameSink | None = None,
        baseline=None,
        holding: bool | None = None,
    ):
        self.task = task if isinstance(task, Task) else Task.parse(task)
        self.layout = layout if isinstance(layout, Layout) else load_layout(layout)
        self.robot = robot or load_robot()
        self.cfg = cfg or SimConfig()
        self.seed = int(seed)
        self.method = method
        self.start_index = start_index
        self.frame_sink = frame_sink
        self.model = None if detector == "oracle" else detector
        if self.model is not None and not callable(self.model):
            raise DetservoError(f"detector must be 'oracle' or a callable, got {detector!r}")
        self.render_frames = self.cfg.render or self.model is not None or frame_sink is not None
        names = [m.name for m in self.layout.machines]
        if self.task.machine not in names:
            raise DetservoError(
                f"machine {self.task.machine!r} is not in layout {self.layout.name!r} "
                f"(machines: {', '.join(names)})"
            )
        ss = np.random.SeedSequence(self.seed).spawn(5)
        self._rng_place = np.random.default_rng(ss[0])
        # the map (what the servo and the open loop are told) and where the machines really
        # stand (what the world, the sensors and the rules use): map + cfg.map_error
        self.map_poses: dict[str, Pose2] = {m.name: (m.x, m.y, m.yaw) for m in self.layout.machines}
        true_layout = self._true_layout()
        self.world, self.T_world_machines = build_world(true_layout)
        self.machine_poses: dict[str, Pose2] = {
            m.name: (m.x, m.y, m.yaw) for m in true_layout.machines
        }
        self.M = self.machine_poses[self.task.machine]  # the task machine's true pose
        self.M_map = self.map_poses[self.task.machine]  # and its map pose
        self.geo = MachineGeometry()
        self.start_pose = tuple(float(v) for v in start_pose)
        self._place_workpieces()
        # what the camera sees comes from the true camera; the servo believes self.robot
        self.true_robot = true_robot(self.robot, self.cfg.camera_error)
        cam = self.true_robot.camera
        self.oracle = OracleDetector(
            self.world, cam.K, (cam.width, cam.height), self.cfg.oracle, seed=ss[1], dist=cam.dist
        )
        self.base = OmniBase(
            self.robot.base.drive,
            self.start_pose,  # type: ignore[arg-type]
            DriveNoise(self.cfg.slip, tuple(self.cfg.odom_scale)),
            seed=ss[2],
        )
        self.nav = NavigationStandIn(self.cfg.nav, seed=ss[3])
        self.grip = GripperAxes(self.robot.gripper, t=0.0)
        self._rng_sensors = np.random.default_rng(ss[4])
        if method == "vs":
            # an exported model's card names its classes and sizes; the oracle's are the scene's
            classes = getattr(self.model, "classes", None) or RCLL_CLASSES
            self.controller = VisualServo(
                self.robot,
                classes=classes,
                detector=self.model,
                latency_compensation=self.cfg.latency_compensation,
                pose_history_s=max(1.0, 2.0 * self.cfg.latency_s),
            )
        elif method == "open-loop":
            from detservo.sim.openloop import OpenLoopGrasp, load_baseline

            self.controller = OpenLoopGrasp(self.robot, baseline or load_baseline())
        else:
            raise DetservoError(f"method must be 'vs' or 'open-loop', got {method!r}")
        self.holding = self.task.action == "put" if holding is None else holding
        self._setup_image_faults()

    # ------------------------------------------------------------------ world set-up
    def _true_layout(self) -> Layout:
        """The layout with each machine where it really stands: map pose ``(x, y, yaw)``
        plus its :class:`~detservo.sim.faults.MapError` offset ``(dx, dy, dyaw)`` (world
        metres; radians about the machine's centre, the origin of its frame)."""
        offsets = self.cfg.map_error.machine_offsets
        unknown = sorted(set(offsets) - set(self.map_poses))
        if unknown:
            raise DetservoError(
                f"map error names machine(s) not in layout {self.layout.name!r}: "
                f"{', '.join(unknown)}"
            )
        if self.cfg.map_error.is_zero:
            return self.layout
        moved = []
        for m in self.layout.machines:
            dx, dy, dyaw = offsets.get(m.name, (0.0, 0.0, 0.0))
            moved.append(dataclasses.replace(m, x=m.x + dx, y=m.y + dy, yaw=m.yaw + dyaw))
        return dataclasses.replace(self.layout, machines=tuple(moved))

    def _place_workpieces(self) -> None:
        """The task's workpiece (picks) at its spot with placement scatter: normal, sigma
        ``placement_sigma`` per axis of the machine frame (x along the belt, y across it).
        On a belt the guide rails (``RAIL_GAP`` = 45 mm apart) leave a 40 mm workpiece
        ``BELT_PLAY`` = 2.5 mm either side, so ``y`` is clipped to that: a workpiece pushed
        further rests against a rail (it cannot stand inside one)."""
        self.wp = None
        if self.task.action != "pick":
            return
        mtype = self.layout.machine(self.task.machine).type
        spots = workpiece_spots(self.T_world_machines[self.task.machine], mtype)
        key = SHELF_SPOT.get(self.task.place, self.task.place)
        if key not in spots:
            raise DetservoError(f"{self.task.machine} ({mtype}) has no spot {self.task.place!r}")
        j = self._rng_place.normal(0.0, self.cfg.placement_sigma, 2)
        if key in ("input", "output"):  # the guide rails hold it: |y| <= their clearance
            j[1] = np.clip(j[1], -BELT_PLAY, BELT_PLAY)
        T = spots[key] @ make_T(t=(j[0], j[1], 0.0))
        self.wp = add_workpiece(self.world, T, base="red")

    @property
    def world_time(self) -> float:
        """The time (s) the world has been moved on to: a frame rendered now is exposed then."""
        return self._t_world

    def true_support(self) -> np.ndarray:
        """The task's true support point (world): the workpiece's bottom centre for a
        pick, the face's support point of :class:`MachineGeometry` for a put."""
        if self.wp is not None and self.task.action == "pick":
            return self.wp.T_world_object[:3, 3].copy()
        p_m, _ = interface_in_machine(self.task, self.geo)
        x, y, _ = compose(self.M, (float(p_m[0]), float(p_m[1]), 0.0))
        return np.array([x, y, p_m[2]])

    # ------------------------------------------------------------------ sensing
    def ee_world(self) -> np.ndarray:
        ee = end_effector_in_base(self.grip.position, self.robot)
        x, y, _ = compose(self.base.pose, (float(ee[0]), float(ee[1]), 0.0))
        return np.array([x, y, ee[2]])

    def camera_pose(self) -> np.ndarray:
        """The true camera's pose in the world (true base pose, true mount)."""
        return T_odom_camera(self.base.pose, self.grip.position, self.true_robot)

    def _setup_image_faults(self) -> None:
        """The camera's image chain (:mod:`detservo.sim.camera_image`, the attempt's image
        stream: child 5 of ``SeedSequence(seed).spawn(8)``) and, with ``gripper_in_view``
        and frames rendered, the gripper's parts in the world
        (:mod:`detservo.sim.gripper_view`), placed at every frame's exposure; a put then
        holds a workpiece between the fingers, hidden from the oracle. The image faults
        act on frames only: on a model detector, on the oracle with ``render`` only by
        the gripper's occlusion (it reads the instance buffer), not on the analytic oracle."""
        from detservo.sim.camera_image import CameraImaging
        from detservo.sim.gripper_view import GripperInView

        faults = self.cfg.image
        self.imaging = None
        self.gripper_view = None
        self._camera_move = None  # (camera pose before, after, duration) of the last move
        self._t_world = 0.0  # s, the time the world has been moved on to
        if faults.is_zero:
            return
        rng = np.random.default_rng(np.random.SeedSequence(self.seed).spawn(8)[5])
        self.imaging = CameraImaging(faults, rng)
        if not (faults.gripper_in_view and self.render_frames):
            return
        self.gripper_view = GripperInView(
            self.world, self.robot.gripper.finger_time_s, closed=self.holding
        )
        self.gripper_view.place(self.ee_world(), self.base.pose[2], 0.0)
        if self.holding and self.wp is None:
            p = self.ee_world()
            T = planar_pose(
                p[0], p[1], self.base.pose[2], z=p[2] + self.cfg.rules.held_bottom_above_p
            )
            self.wp = add_workpiece(self.world, T, base="red", name="held workpiece")
            self.oracle.hidden.add(self.wp.instance)

    def _expose(self, res, t: float) -> np.ndarray:
        """The frame as the camera makes it from the sharp render ``res`` (stamped ``t``)."""
        from detservo.sim.camera_image import exposure_motion

        f = self.cfg.image
        motion = None
        if f.exposure_s > 0 and self._camera_move is not None:
            motion = exposure_motion(*self._camera_move, f.exposure_s)
        with_camera = set(self.gripper_view.instances) if self.gripper_view else set()
        if self.holding and self.wp is not None:
            with_camera.add(self.wp.instance)
        still = np.isin(res.instance_ids, list(with_camera)) if with_camera else None
        return self.imaging.expose(res.rgb, res.depth, res.camera.K, t, motion, still)

    def render_frame(self):
        """The scene rendered by the true camera (intrinsics, lens, pose; a
        ``scene.render.RenderResult``)."""
        from detservo.scene.render import render

        if self.gripper_view is not None:
            self.gripper_view.place(self.ee_world(), self.base.pose[2], self._t_world)

        cam = self.true_robot.camera
        camera = Camera(
            cam.width,
            cam.height,
            cam.fx,
            cam.fy,
            cam.cx,
            cam.cy,
            cam.dist,
            T_world_camera=self.camera_pose(),
        )
        return render(self.world, camera)

    def detect(self):
        """Detections of the frame at the true camera pose; (dets, rgb or None)."""
        if not self.render_frames:
            return self.oracle.analytic(self.camera_pose()), None
        res = self.render_frame()
        rgb = res.rgb if self.imaging is None else self._expose(res, self._t_world)
        if self.model is not None:
            # the servo runs its own detector (it may dither the frame: servo.dither)
            run = self.controller.detect if self.method == "vs" else self.model
            return list(run(rgb)), rgb
        return self.oracle.from_render(res), rgb

    def lidar_scan(self, lc) -> np.ndarray:
        """2D laser hit points (N, 2) in the true base frame, ray-cast against every
        machine footprint, range noise N(0, range_sigma^2) (the open-loop baseline)."""
        from detservo.sim.openloop import footprint_segments, ray_cast

        x, y, yaw = self.base.pose
        rel = np.arange(-0.5 * lc.fov, 0.5 * lc.fov + 1e-12, lc.angle_step)
        segs = np.concatenate(
            [footprint_segments(M, self.geo.footprint) for M in self.machine_poses.values()]
        )
        r = ray_cast((x, y), yaw + rel, segs, lc.max_range)
        r = r + self._rng_sensors.normal(0.0, lc.range_sigma, len(r))
        ok = np.isfinite(r)
        return np.c_[r[ok] * np.cos(rel[ok]), r[ok] * np.sin(rel[ok])]

    def depth_measure(self, dc):
        """The open-loop baseline's depth/ICP stage as a measurement model: the true
        support point and face normal in the true base frame plus the stated noise, or
        None with probability ``fail_prob``. The depth camera measures in the true
        camera's frame and the baseline converts with the believed mount
        (:meth:`_through_believed_mount`)."""
        rng = self._rng_sensors
        fail = rng.random() < dc.fail_prob
        noise = rng.normal(0.0, 1.0, 4) * np.array(
            [dc.sigma_forward, dc.sigma_lateral, dc.sigma_z, dc.sigma_yaw]
        )
        if fail:
            return None
        p = self.true_support()
        q = relative(self.base.pose, (float(p[0]), float(p[1]), 0.0))
        _, n_yaw_m = interface_in_machine(self.task, self.geo)
        n_b = float(wrap_angle(self.M[2] + n_yaw_m - self.base.pose[2]))
        p_b = np.array([q[0], q[1], p[2]])
        if not self.cfg.camera_error.is_zero:
            p_b, n_b = self._through_believed_mount(p_b, n_b)
        return p_b + noise[:3], n_b + noise[3]

    def _through_believed_mount(self, p_base, normal_yaw: float) -> tuple[np.ndarray, float]:
        """A point and a horizontal direction (yaw) of the true base frame, measured
        exactly in the true camera frame and mapped back to the base with the believed
        extrinsics: ``M = T_base_cam_believed T_base_cam_true^-1``, ``p' = M p``, the
        direction ``(cos, sin, 0)`` rotated by M's rotation and its yaw taken."""
        g = self.grip.position
        T_true = T_base_camera(g, self.true_robot)
        M = T_base_camera(g, self.robot) @ invert(T_true)
        p = (M @ np.append(p_base, 1.0))[:3]
        n = M[:3, :3] @ np.array([math.cos(normal_yaw), math.sin(normal_yaw), 0.0])
        return p, math.atan2(n[1], n[0])

    # ------------------------------------------------------------------ rules
    def _machine_local(self, p_world, name: str) -> np.ndarray:
        x, y, _ = relative(self.machine_poses[name], (float(p_world[0]), float(p_world[1]), 0.0))
        return np.array([x, y, p_world[2]])

    def gripper_collision(self) -> str | None:
        p = self.ee_world()
        for name in self.machine_poses:
            q = self._machine_local(p, name)
            inside = abs(q[0]) <= MPS_LENGTH_X / 2 and abs(q[1]) <= MPS_WIDTH_Y / 2
            if inside and q[2] < BELT_TOP - self.cfg.rules.gripper_floor_below_belt:
                return f"gripper hit {name} (end effector at z {q[2]:.3f} m inside its body)"
        return None

    def base_collision(self) -> tuple[float, str | None]:
        r = self.robot.base.drive.radius
        worst, hit = math.inf, None
        for name, M in self.machine_poses.items():
            d = base_clearance(self.base.pose, r, M, self.geo.footprint)
            if d < worst:
                worst = d
            if d <= 0:
                hit = f"base hit {name} (overlap {-1e3 * d:.0f} mm)"
        return worst, hit

    def check_pick(self) -> tuple[bool, float, str]:
        ru = self.cfg.rules
        p = self.ee_world()
        bottom = self.wp.T_world_object[:3, 3]
        top = bottom[2] + self.wp.size[2]
        d = float(np.hypot(*(p[:2] - bottom[:2])))
        if d > ru.pick_tol_xy:
            return False, d, f"pick missed: fingers {1e3 * d:.1f} mm from the workpiece axis"
        if not (bottom[2] - ru.pick_z_below <= p[2] <= top):
            return False, d, f"pick missed: fingers at height {p[2] - bottom[2]:+.3f} m"
        return True, d, "picked"

    def check_put(self) -> tuple[bool, float, str]:
        ru = self.cfg.rules
        p = self.ee_world()
        q = self._machine_local(p, self.task.machine)
        bottom = p[2] + ru.held_bottom_above_p
        L = MPS_LENGTH_X / 2
        if self.task.place == "slide":
            ok_xy = 0.15 <= q[0] <= 0.245 and abs(q[1] - SLIDE_OFFSET) <= 0.012
            surface = SLIDE_TOP
        else:
            s = 1.0 if self.task.place == "input" else -1.0
            ok_xy = L - 0.06 <= s * q[0] <= L - WP_RADIUS + 0.005 and abs(q[1]) <= 0.01
            surface = BELT_TOP
        _, n_yaw_m = interface_in_machine(self.task, self.geo)
        n_yaw = float(wrap_angle(self.M[2] + n_yaw_m))
        target = gripper_target(self.true_support(), self.task, n_yaw, self.robot.targets)
        d = float(np.hypot(*(p[:2] - target[:2])))
        if not ok_xy:
            return False, d, f"put off bounds: released at machine ({q[0]:.3f}, {q[1]:.3f}) m"
        h = bottom - surface
        if not (-ru.put_below <= h <= ru.put_above):
            return False, d, f"put off bounds: released {1e3 * h:.0f} mm above the surface"
        return True, d, "put"

    # ------------------------------------------------------------------ errors for plots
    def true_errors(self, support: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        _, n_yaw_m = interface_in_machine(self.task, self.geo)
        n_yaw = float(wrap_angle(self.M[2] + n_yaw_m))
        off = self.robot.targets
        g = gripper_target(support, self.task, n_yaw, off)
        bt = base_target(g, n_yaw, off)
        e = relative(bt, self.base.pose)
        ee = self.ee_world()
        c, s = math.cos(self.base.pose[2]), math.sin(self.base.pose[2])
        d = g - ee
        ge = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
        return np.array(e), ge

    # ------------------------------------------------------------------ the loop
    @staticmethod
    def exposure_phase(latency: float, dt: float) -> float:
        """When a frame is exposed within a cycle (s after its start): ``m dt - L`` with
        ``m = ceil(L / dt)``, so that it reaches the servo at a cycle time (module doc);
        0 when ``L`` is a whole number of cycles (to 1e-9 s)."""
        m = math.ceil(latency / dt - 1e-9)
        phase = m * dt - latency
        return 0.0 if phase < 1e-9 or dt - phase < 1e-9 else phase

    @staticmethod
    def _arrived(frames: deque, t: float, latency: float):
        """The newest frame that has reached the servo by ``t``, ``(t_exposed, dets,
        rgb)``, dropping the older ones as the servo does; ``(None, [], None)`` if none."""
        got = (None, [], None)
        while frames and frames[0][0] + latency <= t + 1e-9:
            got = frames.popleft()
        return got

    def _move(self, out, nav_run, nav_t0: float, t1: float, duration: float) -> str | None:
        """Move the world on by ``duration`` s to time ``t1`` under the cycle's command:
        the navigation stand-in's run (``out.nav_goal``) or the base velocity, the gripper
        axes, a held workpiece. Returns the navigation status at ``t1`` (None: no run)."""
        status = None
        moved_from = self.camera_pose() if self.imaging is not None else None
        if out.nav_goal is not None:
            o = np.array(self.base.odometry)
            step = np.array(nav_run.pose_at(t1 - nav_t0)) - o
            status = nav_run.status_at(t1 - nav_t0)
            step[2] = wrap_angle(step[2])
            tp = np.array(self.base.pose) + step
            no = o + step
            tp[2], no[2] = wrap_angle(tp[2]), wrap_angle(no[2])
            self.base.set_pose(tp, odom=no)
            self.base.v[:] = 0.0
            self.base.command((0.0, 0.0, 0.0))
        else:
            self.base.command(out.base_velocity)
            self.base.advance(duration)
        self.grip.advance(t1)
        if self.holding and self.wp is not None and self.render_frames:
            p = self.ee_world()
            T = planar_pose(
                p[0], p[1], self.base.pose[2], z=p[2] + self.cfg.rules.held_bottom_above_p
            )
            self.world.move(self.wp.instance, T)
        self._t_world = t1
        if moved_from is not None:
            self._camera_move = (moved_from, self.camera_pose(), duration)
        return status

    def run(self) -> SimResult:
        robot, cfg = self.robot, self.cfg
        dt = robot.base.control_period_s
        ctrl = self.controller
        ctrl.start(self.task, self.M_map, 0.0)  # the controllers know the map, not the truth
        support = self.true_support()
        trace: list[Cycle] = []
        outcome, ok, err = "time limit", False, math.nan
        min_clear = math.inf
        nav_run, nav_t0, nav_goal, status = None, 0.0, None, "active"
        grasp_checked = False
        t = 0.0
        out = None
        # the open-loop baseline never looks at the camera: no frame unless a video wants it
        sees = self.method == "vs" or self.frame_sink is not None
        latency = cfg.latency_s
        phase = self.exposure_phase(latency, dt)
        frames: deque = deque()  # (exposure time, detections, rgb) on their way to the servo
        while t <= cfg.t_max + 1e-9:
            if sees and phase == 0.0:
                frames.append((t, *self.detect()))
            frame_t, dets, rgb = self._arrived(frames, t, latency)
            odom, g = self.base.odometry, self.grip.position
            if self.method == "vs":
                out = ctrl.step(t, odom, g, detections=dets, nav_status=status, frame_time=frame_t)
            else:
                out = ctrl.step(t, odom, g, sensors=self, nav_status=status)
            if self.gripper_view is not None:
                self.gripper_view.command(out.fingers, t)
            be, ge = self.true_errors(support)
            trace.append(
                Cycle(
                    t,
                    out.state,
                    out.step,
                    self.base.pose,
                    odom,
                    g,
                    out.gripper_target,
                    np.asarray(out.base_velocity, float),
                    be,
                    ge,
                    len(dets),
                    bool(out.measured),
                )
            )
            if rgb is not None and self.frame_sink is not None:
                self.frame_sink(rgb, dets, out)
            # grasp rules, as the fingers start to move
            if not grasp_checked and out.fingers is not None:
                grasp_checked = True
                if self.task.action == "pick":
                    gok, err, why = self.check_pick()
                    if gok:
                        self.oracle.hidden.add(self.wp.instance)
                        self.holding = True
                else:
                    gok, err, why = self.check_put()
                    self.holding = False
                if not gok:
                    outcome = why
            if out.finished:
                if out.success and grasp_checked and outcome in ("time limit",):
                    ok, outcome = True, "picked" if self.task.action == "pick" else "put"
                elif not out.success:
                    outcome = f"servo failed: {out.reason}"
                break
            # collisions end the attempt
            hit = self.gripper_collision()
            if out.state != "Search":
                clear, bhit = self.base_collision()
                min_clear = min(min_clear, clear)
                hit = hit or bhit
            if hit:
                outcome = f"collision: {hit}"
                break
            # act
            if out.gripper_send and out.gripper_target is not None:
                self.grip.set_target(out.gripper_target, t)
            if out.nav_goal is not None:
                if nav_run is None or nav_goal != out.nav_goal:
                    nav_run, nav_t0, nav_goal = (
                        self.nav.plan(self.base.odometry, out.nav_goal),
                        t,
                        out.nav_goal,
                    )
            else:
                nav_run, status = None, "active"
            if phase == 0.0:
                status = self._move(out, nav_run, nav_t0, t + dt, dt) or status
            else:  # the next frame is exposed part way through this cycle
                self._move(out, nav_run, nav_t0, t + phase, phase)
                if sees:
                    frames.append((t + phase, *self.detect()))
                status = self._move(out, nav_run, nav_t0, t + dt, dt - phase) or status
            t += dt
        transitions = [tr.to_json() for tr in ctrl.transitions]
        return SimResult(
            success=ok,
            outcome=outcome,
            time_s=float(trace[-1].t if trace else 0.0),
            task=str(self.task),
            start=self.start_index,
            transitions=transitions,
            trace=trace,
            grasp_error_m=float(err),
            min_clearance_m=float(min_clear),
            method=self.method,
        )
