"""Where the gripper and the camera are: base frame <-> gripper axes <-> camera frame.

Frames: odometry ``odom`` (planar, z up); base ``base`` (x forward, y left, z up, origin on
the floor under the robot's centre); camera optical frame (x right, y down, z forward).

- End effector in the base frame: ``p_base = origin_in_base + g`` for gripper axis
  positions ``g = (x, y, z)`` (m).
- Camera centre: ``origin_in_base + (g_x, g_y, 0) + carriage_from_end_effector +
  camera_from_carriage`` (the camera rides on the x/y carriages, not on z).
- Camera orientation: level, looking along base +x, so its axes in the base frame are
  ``x_cam = -y_base``, ``y_cam = -z_base``, ``z_cam = x_base`` (the columns of
  :data:`R_BASE_CAMERA`).
"""

from __future__ import annotations

import numpy as np

from detservo.geometry.planar import Pose2, to_matrix3d
from detservo.servo.robot import RobotConfig

R_BASE_CAMERA = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def camera_position_in_base(gripper_xyz, robot: RobotConfig) -> np.ndarray:
    g = np.asarray(gripper_xyz, dtype=np.float64)
    grip = robot.gripper
    return (
        np.asarray(grip.origin_in_base)
        + np.array([g[0], g[1], 0.0])
        + np.asarray(grip.carriage_from_end_effector)
        + np.asarray(robot.camera.camera_from_carriage)
    )


def T_base_camera(gripper_xyz, robot: RobotConfig) -> np.ndarray:
    """4x4 pose of the camera optical frame in the base frame."""
    T = np.eye(4)
    T[:3, :3] = R_BASE_CAMERA
    T[:3, 3] = camera_position_in_base(gripper_xyz, robot)
    return T


def T_odom_camera(T_odom_base: Pose2, gripper_xyz, robot: RobotConfig) -> np.ndarray:
    """4x4 pose of the camera in the odometry frame: ``T_odom_base * T_base_camera``."""
    return to_matrix3d(T_odom_base) @ T_base_camera(gripper_xyz, robot)


def end_effector_in_base(gripper_xyz, robot: RobotConfig) -> np.ndarray:
    return np.asarray(robot.gripper.origin_in_base) + np.asarray(gripper_xyz, dtype=np.float64)


def gripper_axes_for(p_base, robot: RobotConfig) -> np.ndarray:
    """Gripper axis positions that put the end effector at ``p_base`` (not clamped)."""
    return np.asarray(p_base, dtype=np.float64) - np.asarray(robot.gripper.origin_in_base)


def point_in_base(T_odom_base: Pose2, p_odom) -> np.ndarray:
    """A 3D odometry-frame point expressed in the base frame."""
    M = np.linalg.inv(to_matrix3d(T_odom_base))
    p = np.append(np.asarray(p_odom, dtype=np.float64), 1.0)
    return (M @ p)[:3]


def in_travel(g, robot: RobotConfig, margin: float = 0.0) -> bool:
    g = np.asarray(g, dtype=np.float64)
    lo, hi = robot.gripper.travel_min() + margin, robot.gripper.travel_max() - margin
    return bool(np.all(np.isfinite(g)) and np.all(g >= lo) and np.all(g <= hi))


def in_reach_xy(g, robot: RobotConfig, eps: float = 1e-6) -> bool:
    """Whether the x and y axes can reach ``g`` (within travel, ``eps`` m slack).

    Only x and y decide "out of reach": moving the base can fix those, not z, which is
    clamped to its travel instead."""
    g = np.asarray(g, dtype=np.float64)
    lo, hi = robot.gripper.travel_min()[:2] - eps, robot.gripper.travel_max()[:2] + eps
    return bool(np.all(np.isfinite(g)) and np.all(g[:2] >= lo) and np.all(g[:2] <= hi))


def clamp_travel(g, robot: RobotConfig) -> np.ndarray:
    return np.clip(
        np.asarray(g, dtype=np.float64), robot.gripper.travel_min(), robot.gripper.travel_max()
    )
