"""The open-loop baseline, modelled on the ICP pipeline the paper compares against (Section 2).

Phases (every parameter in ``resources/robots/icp-baseline.yaml``):

1. ``Search``: navigation to the same search pose as visual servoing.
2. ``LidarScan``: stand still ``lidar.standstill_s``; a 2D laser scan at the base origin
   (ray-cast against every machine footprint, range noise ``N(0, range_sigma^2)``) is
   fitted with a line over the beams within ``face_gate`` of the expected face: total
   least squares (the principal axis of the hit points). The face centre is the midpoint
   of the extreme projections on the line; the machine centre lies ``L`` = 0.175 m behind
   it along the face normal ``n`` (pointing to the robot), and the machine yaw is
   ``atan2(n)`` (input face) or ``atan2(n) + pi`` (output face). Base -> odom with the
   odometry of the scan.
3. ``MoveToApproach``: blind (odometry only) base motion, with the same P law as the
   servo, to the base target of the estimated machine, ``approach_offset`` further back.
4. ``DepthScan``: stand still ``depth.standstill_s``; the support point and the face
   normal, measured in the base frame, with the stated errors: ``N(0, sigma_forward^2)``
   along the base's x, ``sigma_lateral`` along y, ``sigma_z``, ``sigma_yaw``; -> odom.
5. ``MoveBaseAndGripper``: blind base motion to the base target of that measurement,
   gripper pre-positioned; then ``AlignGripper``: the gripper axes to the target seen
   from the odometry pose (no new sensing).
6. ``OpenLoopGrasp``: the servo's grasp steps (down, close/open, up, home, back off).
7. ``Done`` or ``Failed`` (timeouts, target out of the gripper's reach, no face in the scan).

Same interface as :class:`~detservo.servo.api.VisualServo`: :meth:`start`, then
:meth:`step` once per cycle, returning a :class:`~detservo.servo.api.ServoOutput`; the
sensors (``lidar_scan``, ``depth_measure``) come from the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from detservo.config import load_config
from detservo.errors import DetservoError
from detservo.geometry.planar import Pose2, compose, relative, wrap_angle
from detservo.resources import shipped
from detservo.servo.api import ServoOutput
from detservo.servo.controllers import BaseController, base_at_target, base_pose_error
from detservo.servo.kinematics import (
    clamp_travel,
    gripper_axes_for,
    in_reach_xy,
    point_in_base,
)
from detservo.servo.robot import RobotConfig
from detservo.servo.sequencing import Transition, grasp_steps
from detservo.servo.targets import (
    MachineGeometry,
    Task,
    base_target,
    expected_position,
    gripper_target,
    search_pose,
)

BASELINE_FILE = shipped("robots") / "icp-baseline.yaml"


@dataclass(frozen=True)
class LidarConfig:
    standstill_s: float
    fov: float
    angle_step: float
    max_range: float
    range_sigma: float
    face_gate: float


@dataclass(frozen=True)
class DepthConfig:
    standstill_s: float
    sigma_forward: float
    sigma_lateral: float
    sigma_z: float
    sigma_yaw: float
    fail_prob: float


@dataclass(frozen=True)
class BaselineConfig:
    lidar: LidarConfig
    approach_offset: float
    depth: DepthConfig
    move_timeout_s: float
    align_timeout_s: float


def load_baseline(source=None) -> BaselineConfig:
    """The baseline's parameters (default ``resources/robots/icp-baseline.yaml``), strict keys."""
    cfg = load_config(BaselineConfig, source or BASELINE_FILE)
    lc, dc = cfg.lidar, cfg.depth
    bad = [
        name
        for name, ok in (
            ("lidar.angle_step", lc.angle_step > 0),
            ("lidar.fov", 0 < lc.fov <= 2 * math.pi),
            ("lidar.max_range", lc.max_range > 0),
            ("lidar.range_sigma", lc.range_sigma >= 0),
            ("depth.fail_prob", 0 <= dc.fail_prob <= 1),
            ("approach_offset", cfg.approach_offset >= 0),
        )
        if not ok
    ]
    if bad:
        raise DetservoError(f"out of range: {', '.join(bad)}", where=source or BASELINE_FILE)
    return cfg


# ---------------------------------------------------------------------------- LiDAR
def footprint_segments(T_world_machine: Pose2, footprint=(0.35, 0.70)) -> np.ndarray:
    """The 4 edges (4, 2, 2) of a machine's rectangle in the world frame."""
    a, b = 0.5 * footprint[0], 0.5 * footprint[1]
    corners = [(a, b), (-a, b), (-a, -b), (a, -b)]
    pts = np.array([compose(T_world_machine, (x, y, 0.0))[:2] for x, y in corners])
    return np.stack([pts, np.roll(pts, -1, axis=0)], axis=1)


def ray_cast(origin, angles, segments, max_range) -> np.ndarray:
    """Range of each ray ``origin + r (cos a, sin a)`` to the nearest segment (inf: none).

    Ray/segment: solve ``o + r d = p + s (q - p)``, ``r >= 0``, ``0 <= s <= 1``."""
    o = np.asarray(origin, dtype=np.float64)
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)  # (R, 2)
    p, q = segments[:, 0], segments[:, 1]  # (S, 2)
    e = q - p
    # 2D cross products; denominators (R, S)
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    w = p[None, :, :] - o
    with np.errstate(divide="ignore", invalid="ignore"):
        r = (w[..., 0] * e[None, :, 1] - w[..., 1] * e[None, :, 0]) / den
        s = (w[..., 0] * d[:, None, 1] - w[..., 1] * d[:, None, 0]) / den
    ok = (np.abs(den) > 1e-12) & (r >= 0) & (s >= 0) & (s <= 1)
    r = np.where(ok, r, np.inf).min(axis=1)
    return np.where(r <= max_range, r, np.inf)


def fit_face(points: np.ndarray, robot_xy) -> tuple[np.ndarray, np.ndarray, float]:
    """Total-least-squares line through ``points`` (N, 2): (face centre, unit normal
    towards ``robot_xy``, rms residual). The centre is the midpoint of the extreme
    projections on the line direction."""
    c = points.mean(axis=0)
    _, sv, vt = np.linalg.svd(points - c, full_matrices=False)
    d = vt[0]
    n = np.array([-d[1], d[0]])
    if n @ (np.asarray(robot_xy) - c) < 0:
        n = -n
    s = (points - c) @ d
    centre = c + 0.5 * (s.min() + s.max()) * d
    rms = float(sv[1] / math.sqrt(len(points))) if len(sv) > 1 else 0.0
    return centre, n, rms


# ---------------------------------------------------------------------------- controller
class OpenLoopGrasp:
    """The baseline's state machine (module docstring); a drop-in for VisualServo in the sim."""

    def __init__(self, robot: RobotConfig, cfg: BaselineConfig, geometry=None):
        self.robot = robot
        self.cfg = cfg
        self.geo = geometry or MachineGeometry()
        self.base = BaseController(robot.base)
        self.log: list[Transition] = []

    @property
    def transitions(self) -> list[Transition]:
        return list(self.log)

    def start(self, task: Task | str, T_odom_machine: Pose2, t: float) -> None:
        self.task = task if isinstance(task, Task) else Task.parse(task)
        self.M_nominal = tuple(float(v) for v in T_odom_machine)
        self.search_goal = search_pose(self.task, self.M_nominal, self.geo, self.robot.targets)
        self.state, self.reason, self.t_state = "Search", "task started", float(t)
        self.steps = grasp_steps(self.task.action)
        self.step_i = 0
        self.log = [Transition(float(t), "start", "Search", "task started")]
        self.targets = None  # (g_odom, base target)
        self.approach = None
        self.grasp_axes = None
        self.back_off = None
        self._new: list[Transition] = []
        self._last_sent = None

    def _go(self, t, state, reason):
        tr = Transition(float(t), self.state, state, reason)
        self.log.append(tr)
        self._new.append(tr)
        self.state, self.reason, self.t_state = state, reason, float(t)
        self.base.reset(t)

    def _targets_from(self, support, normal_yaw):
        g = gripper_target(support, self.task, normal_yaw, self.robot.targets)
        return g, base_target(g, normal_yaw, self.robot.targets)

    # the sensors' processing --------------------------------------------------
    def _machine_from_scan(self, t, odom, sensors) -> bool:
        lc = self.cfg.lidar
        pts_base = sensors.lidar_scan(lc)  # (N, 2) hit points, base frame
        # the expected face line in the base frame
        _, n_yaw = expected_position(self.task, self.M_nominal, self.geo)
        L = self.geo.belt_half_length
        face_c = compose(self.M_nominal, (L if n_yaw_is_input(self.task) else -L, 0.0, 0.0))
        fc = relative(odom, face_c)
        nb = wrap_angle(n_yaw - odom[2])  # inward normal, base frame
        n_in = np.array([math.cos(nb), math.sin(nb)])
        dist = np.abs((pts_base - np.array(fc[:2])) @ n_in)
        lateral = np.abs((pts_base - np.array(fc[:2])) @ np.array([-n_in[1], n_in[0]]))
        sel = pts_base[(dist <= lc.face_gate) & (lateral <= 0.5 * self.geo.footprint[1] + 0.1)]
        if len(sel) < 10:
            self._go(t, "Failed", f"LiDAR: only {len(sel)} beams on the machine face")
            return False
        centre, n_out, rms = fit_face(sel, (0.0, 0.0))
        c_m = centre - L * n_out  # machine centre, base frame
        yaw_b = math.atan2(n_out[1], n_out[0]) + (0.0 if n_yaw_is_input(self.task) else math.pi)
        self.M_est = compose(odom, (float(c_m[0]), float(c_m[1]), float(wrap_angle(yaw_b))))
        support, n_yaw_est = expected_position(self.task, self.M_est, self.geo)
        _g, bt = self._targets_from(support, n_yaw_est)
        self.approach = compose(bt, (-self.cfg.approach_offset, 0.0, 0.0))
        self.lidar_info = (len(sel), rms)
        return True

    def _target_from_depth(self, t, odom, sensors) -> bool:
        meas = sensors.depth_measure(self.cfg.depth)  # (support xyz, normal yaw) base frame
        if meas is None:
            self._go(t, "Failed", "depth: plane/ICP did not converge")
            return False
        p_b, yaw_b = meas
        x, y, _ = compose(odom, (float(p_b[0]), float(p_b[1]), 0.0))
        support = np.array([x, y, float(p_b[2])])
        self.normal_yaw = float(wrap_angle(odom[2] + yaw_b))
        self.targets = self._targets_from(support, self.normal_yaw)
        return True

    # one cycle ------------------------------------------------------------------
    def step(self, t, odom_pose, gripper_position, sensors=None, nav_status="active"):
        t = float(t)
        odom: Pose2 = tuple(float(v) for v in odom_pose)  # type: ignore[assignment]
        grip = np.asarray(gripper_position, dtype=np.float64)
        self._new = []
        cfg, rb = self.cfg, self.robot
        home = np.asarray(rb.gripper.home, dtype=np.float64)
        v = np.zeros(3)
        nav_goal = None
        want = home
        fingers = None
        tol = np.asarray(rb.gripper.aligned_tolerance)
        dwell = t - self.t_state
        st = self.state
        if st == "Search":
            if nav_status == "failed":
                self._go(t, "Failed", "navigation failed")
            elif nav_status == "reached":
                self._go(t, "LidarScan", "navigation reached the search pose")
            else:
                nav_goal = self.search_goal
        elif st == "LidarScan":
            if dwell >= cfg.lidar.standstill_s and self._machine_from_scan(t, odom, sensors):
                n, rms = self.lidar_info
                self._go(
                    t, "MoveToApproach", f"machine pose from {n} beams (rms {1e3 * rms:.1f} mm)"
                )
        elif st == "MoveToApproach":
            e = base_pose_error(odom, self.approach)
            if base_at_target(e, rb.base):
                self._go(t, "DepthScan", "at the approach pose (odometry)")
            elif dwell > cfg.move_timeout_s:
                self._go(t, "Failed", "approach move timed out")
            else:
                v = self.base.command(odom, self.approach, t)
        elif st == "DepthScan":
            if dwell >= cfg.depth.standstill_s and self._target_from_depth(t, odom, sensors):
                self._go(t, "MoveBaseAndGripper", "target pose from the depth measurement")
        elif st == "MoveBaseAndGripper":
            g, bt = self.targets
            want = clamp_travel(gripper_axes_for(point_in_base(bt, g), rb), rb)
            e = base_pose_error(odom, bt)
            if base_at_target(e, rb.base):
                self._go(t, "AlignGripper", "base at target (odometry)")
            elif dwell > cfg.move_timeout_s:
                self._go(t, "Failed", "base move timed out")
            else:
                v = self.base.command(odom, bt, t)
        elif st == "AlignGripper":
            g, _ = self.targets
            axes = gripper_axes_for(point_in_base(odom, g), rb)
            want = clamp_travel(axes, rb)
            if not in_reach_xy(axes, rb):
                self._go(t, "Failed", "target out of the gripper's reach (open loop: no retry)")
            elif np.all(np.abs(grip - want) < tol):
                self.grasp_axes = want
                self.step_i = 0
                self._go(t, "OpenLoopGrasp", "gripper at target")
            elif dwell > cfg.align_timeout_s:
                self._go(t, "Failed", "gripper alignment timed out")
        if self.state == "OpenLoopGrasp":
            want, fingers, v = self._grasp(t, odom, grip)
        elif self.state in ("Done", "Failed"):
            want = home
        send = self._last_sent is None or bool(np.any(np.abs(want - self._last_sent) > 1e-4))
        if send:
            self._last_sent = clamp_travel(want, rb)
        finished = self.state in ("Done", "Failed")
        return ServoOutput(
            t=t,
            state=self.state,
            reason=self.reason,
            step=self.steps[self.step_i] if self.state == "OpenLoopGrasp" else None,
            base_velocity=np.asarray(v, dtype=np.float64),
            nav_goal=nav_goal,
            gripper_target=self._last_sent.copy(),
            gripper_send=send,
            fingers=fingers,
            finished=finished,
            success=(self.state == "Done") if finished else None,
            estimate=None,
            measured=False,
            transitions=list(self._new),
        )

    def _grasp(self, t, odom, grip):
        sc, rb = self.robot.sequencing, self.robot
        pick = self.task.action == "pick"
        g = self.grasp_axes
        down = g - np.array([0.0, 0.0, sc.grasp_down_pick if pick else sc.grasp_down_put])
        step = self.steps[self.step_i]
        v = np.zeros(3)
        fingers = None
        dwell = t - self.t_state
        tol = np.asarray(rb.gripper.aligned_tolerance)
        if step in ("down", "close", "open"):
            want = down
        elif step == "up":
            want = g + np.array([0.0, 0.0, sc.grasp_up_pick if pick else sc.grasp_up_put])
        else:
            want = np.asarray(rb.gripper.home, dtype=np.float64)
        want = clamp_travel(want, rb)
        if step in ("close", "open"):
            fingers = step
            done = dwell >= rb.gripper.finger_time_s
        elif step == "back_off":
            if self.back_off is None:
                self.back_off = compose(odom, (-sc.back_off_m, 0.0, 0.0))
                self.base.reset(t)
            done = base_at_target(base_pose_error(odom, self.back_off), rb.base)
            if not done:
                v = self.base.command(odom, self.back_off, t)
        else:
            done = bool(np.all(np.abs(grip - want) < tol))
        if done:
            if self.step_i + 1 < len(self.steps):
                self.step_i += 1
                self.t_state = t
                self.reason = f"grasp step {step} done"
            else:
                self._go(t, "Done", "grasp finished")
        elif dwell > sc.grasp_step_timeout_s:
            self._go(t, "Failed", f"grasp step {step} timed out")
        return want, fingers, v


def n_yaw_is_input(task: Task) -> bool:
    """Whether the task's face is the machine's input face (+x of the machine frame)."""
    return task.place != "output"
