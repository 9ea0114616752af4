"""The robot's recent poses, so that a late frame is seen from where it was exposed.

A camera frame exposed at ``t_e`` reaches the servo at ``t_e + latency`` (transport plus
the detector's own time), while the base and the gripper move on. Its boxes show the
scene from the camera pose of ``t_e``, so the servo triangulates them with the odometry
pose and the gripper position of ``t_e``, looked up here.

:class:`PoseHistory` keeps ``(t, T_odom_base, gripper axes)`` of the last ``span_s``
seconds, one entry per control cycle, and interpolates between the two entries around
``t_e`` (``t_a <= t_e <= t_b``, ``s = (t_e - t_a) / (t_b - t_a)``):

    x = x_a + s (x_b - x_a),   y = y_a + s (y_b - y_a),
    yaw = wrap(yaw_a + s wrap(yaw_b - yaw_a))            (the short way round at +-pi)
    g = g_a + s (g_b - g_a)                              (gripper axes, m)

This is SE(2) interpolation linear in x, y and the wrapped yaw: exact for a base that
translates at constant velocity, and within ``|v| |omega| dt^2 / 8`` of the arc for one
that also turns (``dt`` the cycle period). A time at an entry returns that entry exactly.
A frame exposed before the oldest entry, or after the newest, has no pose here.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from detservo.geometry.planar import Pose2, wrap_angle


class PoseHistory:
    """``(t, odometry pose, gripper position)`` of the last ``span_s`` seconds (module doc)."""

    def __init__(self, span_s: float = 1.0):
        if not (math.isfinite(span_s) and span_s > 0):
            raise ValueError(f"pose history span must be > 0 s, got {span_s}")
        self.span_s = float(span_s)
        self.entries: deque[tuple[float, Pose2, np.ndarray]] = deque()

    def clear(self) -> None:
        self.entries.clear()

    def add(self, t: float, pose: Pose2, gripper) -> None:
        """Record the pose of time ``t`` (s, not before the newest entry's time); forget
        the entries no longer needed to cover ``[t - span_s, t]``."""
        if self.entries and t < self.entries[-1][0]:
            raise ValueError(f"pose history time {t} is before its newest {self.entries[-1][0]}")
        g = np.asarray(gripper, dtype=np.float64).copy()
        self.entries.append((float(t), tuple(float(v) for v in pose), g))  # type: ignore[arg-type]
        while len(self.entries) >= 2 and self.entries[1][0] <= t - self.span_s:
            self.entries.popleft()

    @property
    def oldest(self) -> float | None:
        return self.entries[0][0] if self.entries else None

    @property
    def newest(self) -> float | None:
        return self.entries[-1][0] if self.entries else None

    def at(self, t: float) -> tuple[Pose2, np.ndarray] | str:
        """``(T_odom_base, gripper axes)`` at time ``t``, interpolated (module doc), or the
        reason there is none (a string): no entries, ``t`` before the oldest entry or
        after the newest."""
        if not self.entries:
            return "no pose recorded yet"
        if not math.isfinite(t):
            return f"frame time {t} is not a finite number"
        t_old, t_new = self.entries[0][0], self.entries[-1][0]
        if t < t_old:
            return (
                f"frame exposed at {t:.3f} s is older than the pose history "
                f"({t_old:.3f}..{t_new:.3f} s)"
            )
        if t > t_new:
            return f"frame exposed at {t:.3f} s is after the newest pose ({t_new:.3f} s)"
        for k in range(len(self.entries) - 1, -1, -1):
            t_a, pose_a, g_a = self.entries[k]
            if t_a == t:
                return pose_a, g_a.copy()
            if t_a < t:
                t_b, pose_b, g_b = self.entries[k + 1]
                return interpolate(pose_a, g_a, pose_b, g_b, (t - t_a) / (t_b - t_a))
        raise AssertionError("unreachable: t lies within the history")


def interpolate(
    pose_a: Pose2, g_a: np.ndarray, pose_b: Pose2, g_b: np.ndarray, s: float
) -> tuple[Pose2, np.ndarray]:
    """The pose and gripper position a fraction ``s`` (0..1) of the way from a to b."""
    x = pose_a[0] + s * (pose_b[0] - pose_a[0])
    y = pose_a[1] + s * (pose_b[1] - pose_a[1])
    yaw = wrap_angle(pose_a[2] + s * wrap_angle(pose_b[2] - pose_a[2]))
    g = np.asarray(g_a, dtype=np.float64) + s * (
        np.asarray(g_b, dtype=np.float64) - np.asarray(g_a, dtype=np.float64)
    )
    return (float(x), float(y), float(yaw)), g
