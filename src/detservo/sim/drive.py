"""The omnidirectional base as the simulator sees it: drive ramps, slip, odometry drift.

Pure kinematics, no rendering. The servo commands a base-frame velocity
``v_cmd = (v_x, v_y, omega)``; the drive's motor controller follows it every drive cycle
``dt`` (0.02 s) with its own limits, per axis ``k``:

    v_k <- v_k + clip(v_cmd,k - v_k, -a dt, +a dt),
    a = accel if the speed grows in magnitude (same sign), else decel,

(translation: 0.4 / 1.5 m/s^2; rotation: 1.6 / 3.2 rad/s^2), and the translational speed
``|(v_x, v_y)|`` is capped at the drive's top speed. The wheels then move the robot:

- true pose:     ``p <- p + R(yaw) (v (1 + s)) dt``, with slip ``s ~ N(0, slip^2)`` drawn per
  axis and drive cycle (the ground does not follow the wheels exactly);
- odometry pose: ``q <- q + R(yaw_q) (v (1 + odom_scale)) dt``, integrating the wheels' own
  speeds with a systematic scale error per axis.

So odometry drifts from the truth through slip and scale error, the way wheel odometry
does. Everything random comes from one seeded generator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from detservo.geometry.planar import Pose2, wrap_angle
from detservo.servo.robot import DriveConfig


@dataclass(frozen=True)
class DriveNoise:
    """Slip (1, standard deviation of the per-cycle relative ground-motion error, per axis)
    and the odometry's systematic scale error per axis (1; x, y, yaw)."""

    slip: float = 0.0
    odom_scale: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if not (math.isfinite(self.slip) and self.slip >= 0):
            raise ValueError(f"slip must be >= 0, got {self.slip}")


def ramp_velocity(v: np.ndarray, v_cmd: np.ndarray, drive: DriveConfig, dt: float) -> np.ndarray:
    """One drive cycle of the motor controller's ramp (see the module docstring)."""
    v = np.asarray(v, dtype=np.float64)
    cmd = np.where(np.isfinite(v_cmd), np.asarray(v_cmd, dtype=np.float64), 0.0)
    acc = np.array([drive.trans_accel, drive.trans_accel, drive.rot_accel])
    dec = np.array([drive.trans_decel, drive.trans_decel, drive.rot_decel])
    growing = (np.abs(cmd) > np.abs(v)) & (np.sign(cmd) * np.sign(v) >= 0)
    step = np.where(growing, acc, dec) * dt
    out = v + np.clip(cmd - v, -step, step)
    speed = math.hypot(out[0], out[1])
    if speed > drive.top_speed:
        out[:2] *= drive.top_speed / speed
    return out


def _integrate(pose: np.ndarray, v: np.ndarray, dt: float) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.array(
        [
            pose[0] + dt * (c * v[0] - s * v[1]),
            pose[1] + dt * (s * v[0] + c * v[1]),
            float(wrap_angle(pose[2] + dt * v[2])),
        ]
    )


class OmniBase:
    """True pose, odometry pose and wheel velocity of the base; ``advance`` in drive cycles."""

    def __init__(
        self,
        drive: DriveConfig,
        pose: Pose2,
        noise: DriveNoise | None = None,
        seed: int = 0,
        t: float = 0.0,
    ):
        self.drive = drive
        self.noise = noise or DriveNoise()
        self.rng = np.random.default_rng(seed)
        self.true_pose = np.asarray(pose, dtype=np.float64).copy()
        self.odom_pose = self.true_pose.copy()
        self.v = np.zeros(3)
        self.v_cmd = np.zeros(3)
        self.t = float(t)

    def command(self, v_cmd) -> None:
        """New velocity command (base frame); non-finite components count as 0."""
        v = np.asarray(v_cmd, dtype=np.float64).reshape(-1)
        self.v_cmd = np.where(np.isfinite(v), v, 0.0) if v.shape == (3,) else np.zeros(3)

    def set_pose(self, pose: Pose2, odom: Pose2 | None = None) -> None:
        """Place the robot (e.g. a navigation stand-in); odometry follows unless given."""
        self.true_pose = np.asarray(pose, dtype=np.float64).copy()
        self.odom_pose = self.true_pose.copy() if odom is None else np.asarray(odom, float).copy()

    def advance(self, duration: float) -> None:
        """Integrate ``duration`` seconds in drive cycles (the last one may be shorter)."""
        left = float(duration)
        scale = 1.0 + np.asarray(self.noise.odom_scale, dtype=np.float64)
        while left > 1e-12:
            dt = min(self.drive.cycle_s, left)
            self.v = ramp_velocity(self.v, self.v_cmd, self.drive, dt)
            slip = self.rng.normal(0.0, self.noise.slip, 3) if self.noise.slip > 0 else 0.0
            self.true_pose = _integrate(self.true_pose, self.v * (1.0 + slip), dt)
            self.odom_pose = _integrate(self.odom_pose, self.v * scale, dt)
            left -= dt
            self.t += dt

    @property
    def odometry(self) -> Pose2:
        return (float(self.odom_pose[0]), float(self.odom_pose[1]), float(self.odom_pose[2]))

    @property
    def pose(self) -> Pose2:
        return (float(self.true_pose[0]), float(self.true_pose[1]), float(self.true_pose[2]))
