"""docs/SERVO.md's driver loop, run against a simulated robot (so the doc stays true)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from detservo.geometry.planar import compose
from detservo.servo.api import RCLL_CLASSES
from detservo.servo.controllers import GripperAxes
from detservo.servo.kinematics import T_odom_camera
from detservo.servo.robot import load_robot

from .servo_loop import Oracle, cylinder_world

DOC = Path(__file__).resolve().parents[2] / "docs" / "SERVO.md"
C_BS = (-1.5, 1.475, 0.0)


class SilhouetteDetector:
    """The detector for :meth:`SimRobot.camera_frame`: the box of the lit pixels. Counts
    the frames that differ from the robot's last one (the servo's dither shifted them)."""

    def __init__(self, robot):
        self.robot, self.shifted = robot, 0

    def __call__(self, frame):
        self.shifted += not np.array_equal(frame, self.robot.last_frame)
        ys, xs = np.nonzero(frame)
        if xs.size == 0:
            return []
        return [((xs.min(), ys.min(), xs.max() + 1, ys.max() + 1), 0, 0.9)]


class SimRobot:
    """Ideal kinematics, navigation moving straight to its goal at 0.5 m/s; its camera
    frame is the object's projected bounding box lit on a black 640 x 480 image."""

    dt = 1 / 15

    def __init__(self, oracle):
        self.oracle = oracle
        self.cfg = load_robot()
        self.t = 0.0
        self.pose = np.array([-0.5, 0.5, math.pi])
        self.v = np.zeros(3)
        self.goal = None
        self.grip = GripperAxes(self.cfg.gripper)
        self.fingers = []

    def machine_pose(self, name):
        return C_BS

    def now(self):
        return self.t

    def odometry(self):
        return tuple(self.pose)

    def gripper_position(self):
        return self.grip.position

    def camera_frame(self):
        frame = np.zeros((480, 640), np.uint8)
        T = T_odom_camera(tuple(self.pose), self.grip.position, self.cfg)
        for box, _, _ in self.oracle(T):
            x1, y1, x2, y2 = np.clip(np.round(box), 0, [640, 480, 640, 480]).astype(int)
            frame[y1:y2, x1:x2] = 255
        self.last_frame = frame
        return frame

    def nav_status(self):
        return "active"

    def navigate_to(self, goal):
        self.goal = np.array(goal)

    def set_base_velocity(self, vx, vy, w):
        self.goal = None
        self.v = np.array([vx, vy, w])

    def move_gripper(self, target):
        self.grip.set_target(target, self.t)

    def set_fingers(self, cmd):
        self.fingers.append(cmd)

    def wait_for_next_cycle(self):
        if self.goal is not None:
            d = self.goal - self.pose
            d[2] = (d[2] + math.pi) % (2 * math.pi) - math.pi
            dist = np.linalg.norm(d[:2])
            self.pose = self.goal if dist < 1e-3 else self.pose + min(1.0, 0.5 * self.dt / dist) * d
        else:
            c, s = math.cos(self.pose[2]), math.sin(self.pose[2])
            v = self.v
            self.pose = self.pose + self.dt * np.array(
                [c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]]
            )
        self.t += self.dt
        self.grip.advance(self.t)


def test_driver_loop_in_docs_runs_to_done(capsys):
    text = DOC.read_text(encoding="utf-8")
    block = re.search(r"<!-- driver-loop:start -->\s*```python\n(.*?)```", text, re.S).group(1)
    x, y, _ = compose(C_BS, (-0.14, 0.0, 0.0))
    K = load_robot().camera.K
    robot = SimRobot(Oracle(cylinder_world(np.array([x, y, 0.90])), 0, K, (640, 480)))
    detector = SilhouetteDetector(robot)
    env = {"robot": robot, "card_classes": RCLL_CLASSES, "my_detector": detector}
    exec(compile(block, str(DOC), "exec"), env)
    assert env["out"].state == "Done"
    assert "close" in robot.fingers
    assert detector.shifted > 0  # robotino.yaml dithers the fine-tune frames
    assert capsys.readouterr().out.startswith("Done pick finished")
