"""Clearance between the round base and a machine's rectangular footprint (planar).

The base is a disc of radius ``r`` about the base pose's origin; a machine is the
rectangle of half extents ``(a, b)`` (along its x and y axes) about its centre, rotated by
its yaw. With ``q`` the base centre in the machine frame, the distance from the disc to
the rectangle is

    d = || max(|q| - (a, b), 0) || - r          if q lies outside the rectangle,
    d = -(min(a - |q_x|, b - |q_y|)) - r        if inside,

negative when they overlap (a collision). Only the base is checked here; the gripper
reaches over the belt end by design, so its collisions need the machine's 3D shape.
"""

from __future__ import annotations

import math

from detservo.geometry.planar import Pose2, relative


def base_clearance(
    T_world_base: Pose2,
    radius: float,
    T_world_machine: Pose2,
    footprint: tuple[float, float] = (0.35, 0.70),
) -> float:
    """Signed distance (m) between the base disc and the machine rectangle (< 0: overlap)."""
    qx, qy, _ = relative(T_world_machine, T_world_base)
    a, b = 0.5 * footprint[0], 0.5 * footprint[1]
    dx, dy = abs(qx) - a, abs(qy) - b
    if dx > 0 or dy > 0:
        return math.hypot(max(dx, 0.0), max(dy, 0.0)) - radius
    return -min(-dx, -dy) - radius


def min_clearance(T_world_base: Pose2, radius: float, machines, footprint=(0.35, 0.70)) -> float:
    """The smallest :func:`base_clearance` over several machine poses."""
    return min(base_clearance(T_world_base, radius, m, footprint) for m in machines)
