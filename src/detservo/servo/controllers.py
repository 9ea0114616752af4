"""Controllers: the base's per-axis P law and the gripper's stepper ramp.

Base (the paper, Section 3.2; the team's skill motor_move)
----------------------------------------------------------
Per axis ``k`` in {x, y, yaw} of the base frame, with error ``e_k`` (m or rad) between
the target and the current pose and ``t`` the time since the motion started (s):

    v_k = 0                                                   if |e_k| <= tol_k
    v_k = sign(e_k) max(v_min, min(v_max, a t, |e_k| K_p))    otherwise,
    K_p = v_max / (a_dec s)          (1/s; a_dec the decel factor, s the decel distance)

``a t`` ramps the speed up from standstill, ``|e| K_p`` brings it down near the target,
``v_min`` keeps the robot moving against friction until it is inside tolerance. Any
input that is not finite gives zero on that axis, so the command never exceeds
``v_max`` whatever the input.

Gripper (paper Section 3.2; D. Austin, "Generate stepper-motor speed profiles in real
time", 2005)
--------------------------------------------------------------------------------------
Per axis, counting motor steps ``i``: the fastest speed that can still stop at the
target is ``v_p(i) = sqrt(2 a |x* - x(i)|)`` (steps/s); the speed accelerates as
``v(i) = min(v_max, v(i-1) + a / v(i-1))`` while ``v_p(i) > v(i-1)``, else decelerates as
``v(i) = v(i-1) - a / v(i-1)``. ``a / v`` is ``a dt`` for the step's duration ``dt = 1/v``.
:func:`ramp_speed_next` is that recursion. :class:`StepperAxis` times the steps the
way the firmware does, with Austin's intervals:

    c_0 = 0.676 sqrt(2 / a),     c_n = c_(n-1) - 2 c_(n-1) / (4 n + 1),   c_n >= 1 / v_max,

and it decelerates (n set to ``-steps_to_stop``, so the same recurrence lengthens the
interval) once the steps left are no more than ``steps_to_stop = v^2 / (2 a)``. The
target can change at any step; a reversal decelerates to a stop first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from detservo.geometry.planar import Pose2, relative
from detservo.servo.robot import BaseAxisConfig, BaseConfig, GripperConfig, StepperAxisConfig

# ----------------------------------------------------------------------------- base


def base_axis_speed(error: float, t_since_start: float, axis: BaseAxisConfig) -> float:
    """The P law of one base axis (m/s or rad/s); see the module docstring."""
    if not (math.isfinite(error) and math.isfinite(t_since_start)):
        return 0.0
    mag = abs(error)
    if mag <= axis.tolerance:
        return 0.0
    ramp = axis.accel * max(0.0, t_since_start)
    v = max(axis.v_min, min(axis.v_max, ramp, mag * axis.gain))
    return math.copysign(min(v, axis.v_max), error)


def base_pose_error(T_odom_base: Pose2, T_odom_target: Pose2) -> np.ndarray:
    """Error ``(e_x, e_y, e_yaw)``: the target in the base frame, ``T_base_target``."""
    return np.asarray(relative(T_odom_base, T_odom_target), dtype=np.float64)


def base_velocity(error_xyyaw, t_since_start: float, cfg: BaseConfig) -> np.ndarray:
    """``(v_x, v_y, omega)`` in the base frame (m/s, m/s, rad/s) from the per-axis law."""
    e = np.asarray(error_xyyaw, dtype=np.float64).reshape(-1)
    if e.shape != (3,):
        return np.zeros(3)
    return np.array(
        [base_axis_speed(float(e[k]), t_since_start, ax) for k, ax in enumerate(cfg.axes())]
    )


def clamp_base_velocity(v, cfg: BaseConfig) -> np.ndarray:
    """Last line of defence: non-finite -> 0, each axis clipped to +/- v_max."""
    v = np.asarray(v, dtype=np.float64).reshape(-1)
    if v.shape != (3,):
        return np.zeros(3)
    lim = np.array([ax.v_max for ax in cfg.axes()])
    v = np.where(np.isfinite(v), v, 0.0)
    return np.clip(v, -lim, lim)


def base_at_target(error_xyyaw, cfg: BaseConfig) -> bool:
    e = np.asarray(error_xyyaw, dtype=np.float64)
    tol = np.array([ax.tolerance for ax in cfg.axes()])
    return bool(np.all(np.isfinite(e)) and np.all(np.abs(e) <= tol))


class BaseController:
    """Thin state over :func:`base_velocity`: remembers when the motion started."""

    def __init__(self, cfg: BaseConfig):
        self.cfg = cfg
        self.t_start: float | None = None

    def reset(self, t: float) -> None:
        self.t_start = t

    def command(self, T_odom_base: Pose2, T_odom_target: Pose2, t: float) -> np.ndarray:
        if self.t_start is None:
            self.t_start = t
        e = base_pose_error(T_odom_base, T_odom_target)
        return clamp_base_velocity(base_velocity(e, t - self.t_start, self.cfg), self.cfg)


# -------------------------------------------------------------------------- gripper


def ramp_speed_next(v_prev: float, steps_left: float, v_max: float, accel: float) -> float:
    """The paper's step recursion (steps/s): accelerate by ``a / v`` while
    ``v_p = sqrt(2 a |steps_left|) > v_prev`` (capped at v_max), else decelerate by ``a / v``."""
    v_p = math.sqrt(2.0 * accel * abs(steps_left))
    if v_p > v_prev:
        return min(v_max, v_prev + accel / v_prev)
    return v_prev - accel / v_prev


class StepperAxis:
    """One stepper axis at step resolution, retargetable while moving.

    Positions in steps internally, metres at the interface; travel limits clamp
    targets. ``advance(t)`` performs every step due up to time ``t`` (s).
    """

    def __init__(
        self,
        axis: StepperAxisConfig,
        max_speed_steps: float,
        accel_steps: float,
        position_m: float = 0.0,
        t: float = 0.0,
    ):
        self.axis = axis
        self.a = float(accel_steps)
        self.c_min = 1.0 / float(max_speed_steps)
        self.c0 = 0.676 * math.sqrt(2.0 / self.a)
        self.lo = math.ceil(axis.travel_min * axis.steps_per_m - 1e-9)
        self.hi = math.floor(axis.travel_max * axis.steps_per_m + 1e-9)
        self.pos = self._clamp(round(position_m * axis.steps_per_m))
        self.target = self.pos
        self.n = 0  # ramp step counter: >0 accelerating/cruising, <0 decelerating, 0 standing
        self.c = 0.0  # current step interval, s
        self.direction = 0
        self.t_next: float | None = None
        self.clock = float(t)
        self.steps_taken = 0

    def _clamp(self, s: int) -> int:
        return int(min(self.hi, max(self.lo, s)))

    @property
    def position_m(self) -> float:
        return self.pos / self.axis.steps_per_m

    @property
    def target_m(self) -> float:
        return self.target / self.axis.steps_per_m

    @property
    def speed_steps(self) -> float:
        """Signed speed, steps/s (0 when standing)."""
        return 0.0 if self.n == 0 or self.c <= 0 else self.direction / self.c

    @property
    def moving(self) -> bool:
        return self.t_next is not None

    def set_target(self, x_m: float, t: float | None = None) -> None:
        """New target (m, clamped to travel). Starts the axis if it stands."""
        if not math.isfinite(x_m):
            return
        if t is not None:
            self.advance(t)
        self.target = self._clamp(round(x_m * self.axis.steps_per_m))
        if self.t_next is None and self.target != self.pos:
            self._plan(self.clock)

    def advance(self, t: float) -> int:
        """Take all steps due up to ``t``; returns the number taken."""
        taken = 0
        while self.t_next is not None and self.t_next <= t:
            t_step = self.t_next
            self.pos += self.direction
            taken += 1
            self._plan(t_step)
        self.clock = max(self.clock, t)
        self.steps_taken += taken
        return taken

    def _plan(self, t_now: float) -> None:
        """After a step (or when starting): choose the next interval, or stop."""
        dist = self.target - self.pos
        speed = 0.0 if self.n == 0 else 1.0 / self.c
        steps_to_stop = int(speed * speed / (2.0 * self.a))
        if dist == 0 and steps_to_stop <= 1:
            self._stop()
            return
        if self.n != 0:
            toward = dist * self.direction > 0
            if self.n > 0 and (not toward or steps_to_stop >= abs(dist)):
                self.n = -steps_to_stop  # begin decelerating
            elif self.n < 0 and toward and steps_to_stop < abs(dist):
                self.n = -self.n  # accelerate again
        if self.n == 0:  # standing (or just ramped down): start towards the target
            if dist == 0:
                self._stop()
                return
            self.direction = 1 if dist > 0 else -1
            self.c = self.c0
            self.n = 1
        else:
            self.c = max(self.c - 2.0 * self.c / (4.0 * self.n + 1.0), self.c_min)
            self.n += 1
        self.t_next = t_now + self.c

    def _stop(self) -> None:
        self.n = 0
        self.c = 0.0
        self.t_next = None


class GripperAxes:
    """The three stepper axes of the gripper (x, y, z), metres at the interface."""

    def __init__(self, cfg: GripperConfig, position=None, t: float = 0.0):
        start = cfg.home if position is None else position
        self.axes = [
            StepperAxis(ax, cfg.max_speed_steps, cfg.accel_steps, float(p), t)
            for ax, p in zip(cfg.axes(), start, strict=True)
        ]

    def set_target(self, xyz, t: float | None = None) -> None:
        for ax, v in zip(self.axes, np.asarray(xyz, dtype=np.float64), strict=True):
            ax.set_target(float(v), t)

    def advance(self, t: float) -> None:
        for ax in self.axes:
            ax.advance(t)

    @property
    def position(self) -> np.ndarray:
        return np.array([ax.position_m for ax in self.axes])

    @property
    def target(self) -> np.ndarray:
        return np.array([ax.target_m for ax in self.axes])

    @property
    def moving(self) -> bool:
        return any(ax.moving for ax in self.axes)


@dataclass(frozen=True)
class StepProfile:
    """Times (s) and signed speeds (steps/s) of every step of a recorded move."""

    times: np.ndarray
    speeds: np.ndarray
    positions: np.ndarray


def record_move(
    axis: StepperAxis,
    target_m: float,
    t0: float = 0.0,
    t_max: float = 60.0,
    retarget: tuple[float, float] | None = None,
) -> StepProfile:
    """Run ``axis`` to ``target_m`` step by step and record each step (for tests and plots).

    ``retarget=(t, x_m)`` changes the target at time ``t`` during the move."""
    axis.set_target(target_m, t0)
    times, speeds, positions = [], [], []
    pending = retarget
    while axis.moving and (axis.t_next or 0.0) <= t0 + t_max:
        if pending is not None and axis.t_next > pending[0]:
            axis.set_target(pending[1], pending[0])
            pending = None
            continue
        t = axis.t_next
        axis.advance(t)
        times.append(t)
        speeds.append(axis.speed_steps)
        positions.append(axis.pos)
    return StepProfile(np.asarray(times), np.asarray(speeds), np.asarray(positions))
