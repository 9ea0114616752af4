"""A navigation stand-in for Search: drive to a goal pose with a realistic imprecision.

Not a planner. The robot moves from ``start`` to ``goal`` (one planar frame) along the
straight segment while turning, both at constant rates, and arrives at the goal
perturbed by the localisation/controller error ``N(0, pos_sigma^2)`` per axis and
``N(0, yaw_sigma^2)``; with probability ``fail_prob`` the attempt fails (the nav stack
gives up) halfway. Duration:

    T = max(dist / speed, |wrap(yaw_goal - yaw_start)| / yaw_rate) + settle_s

Seeded: the same seed gives the same arrivals. The pose at time t interpolates linearly
from the start to the perturbed arrival (yaw along the shortest turn).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from detservo.geometry.planar import Pose2, wrap_angle


@dataclass(frozen=True)
class NavConfig:
    speed: float = 0.6  # m/s, the Robotino's practical top speed
    yaw_rate: float = 1.0  # rad/s
    pos_sigma: float = 0.03  # m, per axis at arrival
    yaw_sigma: float = 0.03  # rad at arrival
    settle_s: float = 0.5  # s, the final slow-down and stop
    fail_prob: float = 0.0

    def __post_init__(self):
        for name in ("speed", "yaw_rate"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0")
        for name in ("pos_sigma", "yaw_sigma", "settle_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0")
        if not 0 <= self.fail_prob <= 1:
            raise ValueError("fail_prob must be in [0, 1]")


@dataclass(frozen=True)
class NavRun:
    """One navigation run: where it starts, where it ends up, how long it takes."""

    start: Pose2
    end: Pose2
    duration: float
    failed: bool

    def pose_at(self, t: float) -> Pose2:
        s = 1.0 if self.duration <= 0 else min(1.0, max(0.0, t / self.duration))
        dyaw = float(wrap_angle(self.end[2] - self.start[2]))
        return (
            self.start[0] + s * (self.end[0] - self.start[0]),
            self.start[1] + s * (self.end[1] - self.start[1]),
            float(wrap_angle(self.start[2] + s * dyaw)),
        )

    def status_at(self, t: float) -> str:
        """ "active" while driving, then "reached" or "failed" (the API's nav_status)."""
        if t < self.duration:
            return "active"
        return "failed" if self.failed else "reached"


class NavigationStandIn:
    def __init__(self, cfg: NavConfig | None = None, seed: int = 0):
        self.cfg = cfg or NavConfig()
        self.rng = np.random.default_rng(seed)

    def plan(self, start: Pose2, goal: Pose2) -> NavRun:
        c = self.cfg
        failed = bool(self.rng.random() < c.fail_prob)
        err = self.rng.normal(0.0, 1.0, 3) * np.array([c.pos_sigma, c.pos_sigma, c.yaw_sigma])
        if failed:  # gives up halfway
            end = (0.5 * (start[0] + goal[0]), 0.5 * (start[1] + goal[1]), start[2])
        else:
            end = (goal[0] + err[0], goal[1] + err[1], float(wrap_angle(goal[2] + err[2])))
        dist = math.hypot(end[0] - start[0], end[1] - start[1])
        turn = abs(float(wrap_angle(end[2] - start[2])))
        duration = max(dist / c.speed, turn / c.yaw_rate) + c.settle_s
        return NavRun(tuple(start), end, duration, failed)  # type: ignore[arg-type]
