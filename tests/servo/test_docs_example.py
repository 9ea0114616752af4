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


class SimRobot:
    """Ideal kinematics, navigation moving straight to its goal at 0.5 m/s."""

    dt = 1 / 15

    def __init__(self):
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
        return T_odom_camera(tuple(self.pose), self.grip.position, self.cfg)  # the "image"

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
    robot = SimRobot()
    x, y, _ = compose(C_BS, (-0.14, 0.0, 0.0))
    oracle = Oracle(cylinder_world(np.array([x, y, 0.90])), 0, robot.cfg.camera.K, (640, 480))
    env = {"robot": robot, "card_classes": RCLL_CLASSES, "my_detector": oracle}
    exec(compile(block, str(DOC), "exec"), env)
    assert env["out"].state == "Done"
    assert "close" in robot.fingers
    assert capsys.readouterr().out.startswith("Done pick finished")
