"""A tiny closed loop for the API tests: ideal kinematics and an analytic oracle.

Independent of the code under test: the oracle builds the object's silhouette from
world-frame geometry (cylinder rings / face corners), moves it into the camera frame
with the robot's pose and projects it with cv2.projectPoints.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from detservo.geometry.planar import to_matrix3d
from detservo.servo.api import VisualServo
from detservo.servo.controllers import GripperAxes
from detservo.servo.kinematics import T_odom_camera


def project_box(points_odom, T_odom_cam, K, size):
    if len(points_odom) == 0:
        return None
    T_cam_odom = np.linalg.inv(T_odom_cam)
    P = (T_cam_odom @ np.c_[points_odom, np.ones(len(points_odom))].T).T[:, :3]
    if np.any(P[:, 2] <= 0.02):
        return None
    uv, _ = cv2.projectPoints(
        np.ascontiguousarray(P.reshape(-1, 1, 3)), np.zeros(3), np.zeros(3), K, None
    )
    uv = uv.reshape(-1, 2)
    box = np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
    W, H = size
    if box[0] < 0 or box[1] < 0 or box[2] > W - 1 or box[3] > H - 1:
        return None
    return box


def cylinder_world(bottom, d=0.04, h=0.025, n=360):
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = np.c_[bottom[0] + d / 2 * np.cos(phi), bottom[1] + d / 2 * np.sin(phi), np.zeros(n)]
    return np.vstack([ring + np.array([0, 0, bottom[2]]), ring + np.array([0, 0, bottom[2] + h])])


def face_world(bottom_centre, lateral_yaw, w, h):
    m = np.array([math.cos(lateral_yaw), math.sin(lateral_yaw), 0.0])
    c = np.asarray(bottom_centre, float)
    up = np.array([0, 0, h])
    return np.array([c - w / 2 * m, c + w / 2 * m, c - w / 2 * m + up, c + w / 2 * m + up])


class Oracle:
    """Ground-truth boxes with optional noise and misses (seeded)."""

    def __init__(self, points_odom, class_id, K, size, noise_px=0.0, miss=0.0, seed=0, extra=None):
        self.points = points_odom
        self.class_id = class_id
        self.K, self.size = K, size
        self.noise, self.miss = noise_px, miss
        self.rng = np.random.default_rng(seed)
        self.extra = extra or []

    def __call__(self, T_odom_cam):
        dets = list(self.extra)
        box = project_box(self.points, T_odom_cam, self.K, self.size)
        if box is not None and self.rng.random() >= self.miss:
            box = box + self.rng.normal(0, self.noise, 4) if self.noise else box
            dets.append((box, self.class_id, 0.9))
        return dets


def run_loop(
    servo: VisualServo,
    oracle: Oracle,
    start_pose,
    t_max=60.0,
    dt=1 / 15,
    slip=0.0,
    seed=0,
    record=False,
):
    """Drive the servo to the end. Navigation stand-in: in Search, move towards the goal at
    0.5 m/s along a straight line, "reached" once there. Returns (outputs, final pose,
    gripper), or with ``record`` (outputs, [(pose, gripper position) per cycle])."""
    rng = np.random.default_rng(seed)
    pose = np.array(start_pose, dtype=float)
    grip = GripperAxes(servo.robot.gripper, t=0.0)
    outs = []
    states = []
    t = 0.0
    status = "active"
    while t < t_max:
        g = grip.position
        T = T_odom_camera(tuple(pose), g, servo.robot)
        dets = oracle(T)
        out = servo.step(t, tuple(pose), g, detections=dets, nav_status=status)
        outs.append(out)
        states.append((pose.copy(), g.copy()))
        if out.finished:
            break
        if out.gripper_send and out.gripper_target is not None:
            grip.set_target(out.gripper_target, t)
        if out.nav_goal is not None:
            goal = np.array(out.nav_goal)
            d = goal - pose
            d[2] = (d[2] + math.pi) % (2 * math.pi) - math.pi
            step = min(1.0, 0.5 * dt / max(1e-9, np.linalg.norm(d[:2])))
            arrived = np.linalg.norm(d[:2]) <= 1e-3
            pose = goal if arrived else pose + step * d
            status = "reached" if arrived else "active"
        else:
            status = "active"
            v = out.base_velocity * (1.0 + slip * rng.normal(size=3))
            c, s = math.cos(pose[2]), math.sin(pose[2])
            pose = pose + dt * np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
        t += dt
        grip.advance(t)
    if record:
        return outs, states
    return outs, pose, grip


__all__ = ["Oracle", "cylinder_world", "face_world", "project_box", "run_loop", "to_matrix3d"]


def box_corners_world(T_odom_machine, x_range, y_range, z_range):
    """The 8 corners (odom) of an axis-aligned box given in the machine frame."""
    mx, my, myaw = T_odom_machine
    c, s = math.cos(myaw), math.sin(myaw)
    pts = []
    for x in x_range:
        for y in y_range:
            for z in z_range:
                pts.append((mx + c * x - s * y, my + s * x + c * y, z))
    return np.array(pts)


def run_drive_loop(
    servo: VisualServo,
    oracle: Oracle,
    start_pose,
    noise,
    seed=0,
    t_max=60.0,
    dt=1 / 15,
    nav=None,
):
    """As run_loop, but the base is the drive model (ramps, slip, odometry drift): the
    servo sees odometry, the oracle the true pose. Navigation (Search): with ``nav`` (a
    NavigationStandIn) its run from the odometry pose to the goal, else a straight line
    at 0.5 m/s that arrives exactly; the true pose moves by the same steps. Returns
    (outputs, [(true pose, odom pose, gripper position) per cycle])."""
    from detservo.sim.drive import OmniBase

    def wrap(a):
        return (a + math.pi) % (2 * math.pi) - math.pi

    base = OmniBase(servo.robot.base.drive, tuple(start_pose), noise, seed=seed)
    grip = GripperAxes(servo.robot.gripper, t=0.0)
    outs, states = [], []
    t = 0.0
    run, run_t0, run_goal, status = None, 0.0, None, "active"
    while t < t_max:
        g = grip.position
        dets = oracle(T_odom_camera(base.pose, g, servo.robot))
        out = servo.step(t, base.odometry, g, detections=dets, nav_status=status)
        outs.append(out)
        states.append((np.array(base.pose), np.array(base.odometry), g.copy()))
        if out.finished:
            break
        if out.gripper_send and out.gripper_target is not None:
            grip.set_target(out.gripper_target, t)
        if out.nav_goal is not None:
            odom = np.array(base.odometry)
            if nav is not None:
                if run is None or run_goal != out.nav_goal:
                    run, run_t0, run_goal = nav.plan(tuple(odom), out.nav_goal), t, out.nav_goal
                step = np.array(run.pose_at(t + dt - run_t0)) - odom
                status = run.status_at(t + dt - run_t0)
            else:
                d = np.array(out.nav_goal) - odom
                d[2] = wrap(d[2])
                dist = np.linalg.norm(d[:2])
                step = d if dist < 1e-3 else min(1.0, 0.5 * dt / dist) * d
            step[2] = wrap(step[2])
            new_true, new_odom = np.array(base.pose) + step, odom + step
            new_true[2], new_odom[2] = wrap(new_true[2]), wrap(new_odom[2])
            base.set_pose(new_true, odom=new_odom)
            base.v[:] = 0.0
            base.command((0.0, 0.0, 0.0))
        else:
            run, status = None, "active"
            base.command(out.base_velocity)
            base.advance(dt)
        t += dt
        grip.advance(t)
    return outs, states
