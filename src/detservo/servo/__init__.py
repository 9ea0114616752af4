"""detservo.servo: the robot side of visual servoing (numpy, OpenCV, onnxruntime; no torch).

- :class:`VisualServo` (:mod:`.api`): the robot-facing object, one ``step`` per cycle.
- :mod:`.tracking`: triangulate detections and filter them in the odometry frame.
- :mod:`.pose_history`: the recent poses a late frame is triangulated with (latency).
- :mod:`.targets`: tasks, machine support points, base / gripper / search poses.
- :mod:`.controllers`: the base P law and the gripper's stepper ramp.
- :mod:`.sequencing`: the task state machine (Search ... Done / Failed).
- :mod:`.robot`: the robot config (``resources/robots/*.yaml``); :mod:`.kinematics`: frames.
"""

from detservo.servo.api import ObjectClass, ServoOutput, VisualServo
from detservo.servo.robot import RobotConfig, load_robot
from detservo.servo.sequencing import State, Transition
from detservo.servo.targets import MachineGeometry, Task
from detservo.servo.tracking import Detection

__all__ = [
    "Detection",
    "MachineGeometry",
    "ObjectClass",
    "RobotConfig",
    "ServoOutput",
    "State",
    "Task",
    "Transition",
    "VisualServo",
    "load_robot",
]
