"""The servo node's logic, transport-free: ROS 2 messages in, one
:meth:`VisualServo.step` per control cycle, ROS 2 messages out.

A transport (:mod:`~detservo.ros2.dds`, :mod:`~detservo.ros2.rclpy_node`) hands each
sample it takes to :meth:`ServoNode.receive` with the sample's role
(:data:`~detservo.ros2.config.ROLE_TYPES`) and publishes the ``(role, message)`` pairs
it returns, in order.

The cycle: each odometry message is a cycle at its header stamp ``t`` (s), once at
least 0.9 control periods (``robot.base.control_period_s``) have passed since the last
cycle (an odometry faster than the servo is thinned). The cycle steps the servo with

- the odometry pose ``(x, y, yaw)`` of the message (``yaw`` from its quaternion),
- the gripper's axes from the newest joint state (by the ``gripper_joints`` names),
- the newest frame that arrived since the last cycle: an image run through the
  detector, or an external detector's ``detections_in``, with ``frame_time`` = the
  frame's header stamp, so that the servo triangulates it with the pose of the
  exposure (:class:`~detservo.servo.pose_history.PoseHistory`); frames that arrived
  before a newer one are dropped, as the simulator drops them. No frame: no detections.
- the navigation status (``active`` until ``nav_status`` says otherwise; reset to
  ``active`` when a new goal is sent).

and publishes, in this order: ``detections`` (stamped with the frame's stamp, camera
frame), ``target_pose`` (the tracked target, odom frame, yaw = the face's inward
normal), ``nav_goal`` (when the goal is new or moved; the navigation owns the base
while the state is Search), ``cmd_vel`` (outside Search, every cycle), the
``gripper_command`` (a JointState of the three axes, when the servo re-sends it),
``fingers`` (``"open"``/``"close"`` while a finger step runs), the cycle's ``state``
(JSON) last, and ``result`` (JSON) once the task has finished.

A task request (``task``, std_msgs/String) is JSON or YAML,
``{"task": "pick:C-BS:output", "machine": [x, y, yaw]}`` (the machine's pose in the
odom frame, m and rad); it starts at the next cycle. Anything the node cannot use (a
malformed request, an image of an unsupported encoding, a joint state without the
gripper's joints, a detection of an unknown class) is logged as one line and dropped;
so is a message whose handling fails otherwise (a detector that raises): the node keeps
running.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from detservo.config import parse_yaml
from detservo.errors import DetservoError
from detservo.ros2 import msgs as m
from detservo.ros2.config import NodeConfig
from detservo.servo.api import ServoOutput, VisualServo
from detservo.servo.targets import Task
from detservo.servo.tracking import Detection

#: image encodings the node reads (8 bits, three channels)
ENCODINGS = ("rgb8", "bgr8")

Outgoing = list[tuple[str, object]]


@dataclass
class TaskRequest:
    task: Task
    machine: tuple[float, float, float]


def parse_task_request(text: str) -> TaskRequest:
    """``{"task": "ACTION:MACHINE:PLACE", "machine": [x, y, yaw]}`` (JSON or YAML)."""
    data = parse_yaml(text, "task request")
    if not isinstance(data, dict):
        raise DetservoError(f"task request: expected a mapping, got {type(data).__name__}")
    unknown = sorted(set(data) - {"task", "machine"})
    if unknown:
        raise DetservoError(f"task request: unknown key {unknown[0]!r} (keys: task, machine)")
    if "task" not in data or "machine" not in data:
        raise DetservoError("task request: needs 'task' and 'machine'")
    pose = data["machine"]
    if (
        not isinstance(pose, list)
        or len(pose) != 3
        or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in pose)
        or not all(math.isfinite(v) for v in pose)
    ):
        raise DetservoError(f"task request: machine must be [x, y, yaw], got {pose!r}")
    return TaskRequest(
        Task.parse(str(data["task"])), (float(pose[0]), float(pose[1]), float(pose[2]))
    )


def decode_image(msg: m.Image, colour: str) -> np.ndarray:
    """The (H, W, 3) uint8 frame of an ``rgb8``/``bgr8`` Image in channel order ``colour``
    (rows of ``step`` bytes, padding dropped)."""
    if msg.encoding not in ENCODINGS:
        raise DetservoError(
            f"image encoding {msg.encoding!r} is not supported ({', '.join(ENCODINGS)})"
        )
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h == 0 or w == 0 or step < 3 * w or len(msg.data) < step * h:
        raise DetservoError(
            f"image {w}x{h} step {step} does not fit its {len(msg.data)} bytes of data"
        )
    rows = np.frombuffer(msg.data, dtype=np.uint8, count=step * h).reshape(h, step)
    frame = rows[:, : 3 * w].reshape(h, w, 3)
    if msg.encoding[:3].upper() != colour:
        return cv2.cvtColor(frame, cv2.COLOR_RGB2BGR)  # the same swap either way
    return np.ascontiguousarray(frame)


def decode_compressed(msg: m.CompressedImage, colour: str) -> np.ndarray:
    """The frame of a JPEG/PNG CompressedImage (OpenCV decodes to BGR)."""
    buf = np.frombuffer(msg.data, dtype=np.uint8)
    frame = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
    if frame is None:
        raise DetservoError(f"compressed image (format {msg.format!r}) could not be decoded")
    return frame if colour == "BGR" else cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)


def encode_detections(dets, names, stamp_s: float, frame_id: str) -> m.Detection2DArray:
    """Detections (xyxy px) as a Detection2DArray: box centre and size, class by name."""
    header = m.Header(m.stamp(stamp_s), frame_id)
    out = []
    for d in dets:
        x1, y1, x2, y2 = (float(v) for v in d.box)
        name = names[d.class_id] if 0 <= d.class_id < len(names) else str(d.class_id)
        hyp = m.ObjectHypothesisWithPose(m.ObjectHypothesis(name, float(d.score)))
        box = m.BoundingBox2D(
            m.Pose2D(m.Point2D(0.5 * (x1 + x2), 0.5 * (y1 + y2))), x2 - x1, y2 - y1
        )
        out.append(m.Detection2D(header, [hyp], box, ""))
    return m.Detection2DArray(header, out)


def decode_detections(msg: m.Detection2DArray, names) -> list[Detection]:
    """Detections of an external detector: each Detection2D's best hypothesis, its class
    by name (or id number) in ``names``; box xyxy from centre and size."""
    out = []
    for det in msg.detections:
        if not det.results:
            raise DetservoError("a detection has no hypothesis (class and score)")
        hyp = max(det.results, key=lambda r: r.hypothesis.score).hypothesis
        if hyp.class_id in names:
            cid = names.index(hyp.class_id)
        elif hyp.class_id.isdigit() and int(hyp.class_id) < len(names):
            cid = int(hyp.class_id)
        else:
            raise DetservoError(
                f"detection class {hyp.class_id!r} is not one of {', '.join(names)}"
            )
        c, sx, sy = det.bbox.center.position, det.bbox.size_x, det.bbox.size_y
        box = (c.x - 0.5 * sx, c.y - 0.5 * sy, c.x + 0.5 * sx, c.y + 0.5 * sy)
        if not all(math.isfinite(v) for v in box) or sx <= 0 or sy <= 0:
            raise DetservoError(f"detection box {box} is not a finite box")
        out.append(Detection(box, cid, float(hyp.score)))
    return out


class ServoNode:
    """The node's state between messages (module doc). ``servo``: a VisualServo with the
    robot, classes and detector; ``colour``: the channel order its detector takes;
    ``log``: where one-line messages go."""

    def __init__(
        self,
        cfg: NodeConfig,
        servo: VisualServo,
        colour: str = "BGR",
        log: Callable[[str], None] = print,
    ):
        self.cfg = cfg
        self.servo = servo
        self.colour = colour
        self.log = log
        self.names = [str(getattr(c, "name", c)) for c in servo.classes]
        self.period = servo.robot.base.control_period_s
        self.pending: TaskRequest | None = None
        self.active = False
        self.last_cycle: float | None = None
        self.gripper: np.ndarray | None = None
        self.frame: tuple[float, np.ndarray] | None = None  # (stamp, image)
        self.external: tuple[float, list[Detection]] | None = None  # (stamp, detections)
        self.nav_status = "active"
        self.sent_goal = None
        self.step_s: list[float] = []  # wall time of VisualServo.step per cycle
        self.detect_s: list[float] = []  # wall time of the detector per frame
        self.cycle_s: list[float] = []  # wall time of the whole cycle (step included)

    # ------------------------------------------------------------------ inputs
    def receive(self, role: str, msg) -> Outgoing:
        """Take one sample; returns what to publish (a cycle's messages on odometry)."""
        try:
            return getattr(self, "_on_" + role)(msg) or []
        except DetservoError as exc:
            self.log(f"rejected {role} message: {exc}")
            return self._rejection(role, str(exc))
        except Exception as exc:  # the node outlives a message it cannot handle
            why = f"{type(exc).__name__}: {exc}".splitlines()[0]
            self.log(f"failed on {role} message ({why}); the node goes on")
            return self._rejection(role, why)

    def _rejection(self, role: str, why: str) -> Outgoing:
        if role != "task":
            return []
        return [("state", m.String(json.dumps({"state": "Rejected", "reason": why})))]

    def _on_task(self, msg: m.String) -> Outgoing:
        self.pending = parse_task_request(msg.data)
        self.log(f"task {self.pending.task} at machine {self.pending.machine} (next cycle)")
        return []

    def _on_image(self, msg: m.Image) -> None:
        self.frame = (m.seconds(msg.header.stamp), decode_image(msg, self.colour))

    def _on_compressed_image(self, msg: m.CompressedImage) -> None:
        self.frame = (m.seconds(msg.header.stamp), decode_compressed(msg, self.colour))

    def _on_detections_in(self, msg: m.Detection2DArray) -> None:
        self.external = (m.seconds(msg.header.stamp), decode_detections(msg, self.names))

    def _on_joint_states(self, msg: m.JointState) -> None:
        if len(msg.position) != len(msg.name):
            raise DetservoError(f"{len(msg.name)} names but {len(msg.position)} positions")
        pos = dict(zip(msg.name, msg.position, strict=True))
        missing = [j for j in self.cfg.gripper_joints if j not in pos]
        if missing:
            raise DetservoError(f"joint state has no {', '.join(missing)}")
        self.gripper = np.array([pos[j] for j in self.cfg.gripper_joints], dtype=np.float64)

    def _on_nav_status(self, msg: m.String) -> None:
        if msg.data not in ("active", "reached", "failed"):
            raise DetservoError(f"nav status must be active, reached or failed, not {msg.data!r}")
        self.nav_status = msg.data

    def _on_odometry(self, msg: m.Odometry) -> Outgoing:
        t = m.seconds(msg.header.stamp)
        if (
            self.last_cycle is not None
            and self.last_cycle <= t < self.last_cycle + 0.9 * self.period
        ):
            return []
        p = msg.pose.pose
        return self.cycle(t, (p.position.x, p.position.y, m.quaternion_yaw(p.orientation)))

    # ------------------------------------------------------------------ the cycle
    def cycle(self, t: float, odom_pose) -> Outgoing:
        t_start = time.perf_counter()
        self.last_cycle = t
        out: Outgoing = []
        if self.pending is not None:
            req, self.pending = self.pending, None
            try:
                self.servo.start(req.task, req.machine, t)
            except DetservoError as exc:
                self.log(f"rejected task: {exc}")
                return self._rejection("task", str(exc))
            self.active, self.sent_goal, self.nav_status = True, None, "active"
        if not self.active:
            return out
        grip = self.gripper if self.gripper is not None else np.full(3, np.nan)
        frame_time, dets = None, []
        frame, external = self.frame, self.external
        self.frame = self.external = None  # each frame is used once, whatever happens
        if frame is not None:
            frame_time, image = frame
            t_detect = time.perf_counter()
            dets = self.servo.detect(image)
            self.detect_s.append(time.perf_counter() - t_detect)
        elif external is not None:
            frame_time, dets = external
        t_step = time.perf_counter()
        res = self.servo.step(
            t, odom_pose, grip, detections=dets, nav_status=self.nav_status, frame_time=frame_time
        )
        self.step_s.append(time.perf_counter() - t_step)
        if frame_time is not None:
            out.append(
                (
                    "detections",
                    encode_detections(dets, self.names, frame_time, self.cfg.frames.camera),
                )
            )
        out += self._commands(t, res)
        self.cycle_s.append(time.perf_counter() - t_start)
        return out

    def _commands(self, t: float, res: ServoOutput) -> Outgoing:
        out: Outgoing = []
        header = m.Header(m.stamp(t), self.cfg.frames.odom)
        if res.estimate is not None:
            p = m.Point(*(float(v) for v in res.estimate))
            quat = m.yaw_quaternion(float(getattr(self.servo, "normal_yaw", 0.0)))
            out.append(("target_pose", m.PoseStamped(header, m.Pose(p, quat))))
        if res.nav_goal is not None and res.nav_goal != self.sent_goal:
            x, y, yaw = res.nav_goal
            goal = m.Pose(m.Point(float(x), float(y), 0.0), m.yaw_quaternion(float(yaw)))
            out.append(("nav_goal", m.PoseStamped(header, goal)))
            self.sent_goal, self.nav_status = res.nav_goal, "active"
        if res.nav_goal is None:
            self.sent_goal = None
            vx, vy, wz = (float(v) for v in res.base_velocity)
            out.append(("cmd_vel", m.Twist(m.Vector3(vx, vy, 0.0), m.Vector3(0.0, 0.0, wz))))
        if res.gripper_send and res.gripper_target is not None:
            cmd = m.JointState(
                header=m.Header(m.stamp(t), ""),
                name=list(self.cfg.gripper_joints),
                position=[float(v) for v in res.gripper_target],
            )
            out.append(("gripper_command", cmd))
        if res.fingers is not None:
            out.append(("fingers", m.String(res.fingers)))
        out.append(("state", m.String(json.dumps(state_json(res)))))
        if res.finished:
            self.active = False
            result = self.servo.result_json(t)
            self.log(f"task {result['task']}: {'Done' if result['success'] else 'Failed'}")
            out.append(("result", m.String(json.dumps(result))))
        return out


def state_json(res: ServoOutput) -> dict:
    """The cycle's ``state`` message: ``t``, state, step, reason, finished, success,
    measured, frame_skipped, estimate (odom frame, m, or null)."""
    return {
        "t": res.t,
        "state": res.state,
        "step": res.step,
        "reason": res.reason,
        "finished": res.finished,
        "success": res.success,
        "measured": bool(res.measured),
        "frame_skipped": res.frame_skipped,
        "estimate": None if res.estimate is None else [float(v) for v in res.estimate],
    }


def build_node(
    cfg: NodeConfig,
    robot=None,
    model: str = "external",
    score: float | None = None,
    log: Callable[[str], None] = print,
    threads: int | None = None,
) -> ServoNode:
    """The node with ``robot`` (a RobotConfig, YAML path or shipped name) and ``model``:
    an exported ``.onnx`` (run on the camera frames) or ``"external"`` (detections come
    on ``detections_in``; the RCLL classes). ``threads``: onnxruntime's (default all cores)."""
    from detservo.servo.api import RCLL_CLASSES

    if model == "external":
        servo = VisualServo(robot, classes=RCLL_CLASSES, detector=None)
        return ServoNode(cfg, servo, log=log)
    from detservo.servo.detector import Detector

    det = Detector(model, colour="BGR", score_threshold=score, threads=threads)
    servo = VisualServo(robot, classes=det.classes, detector=det)
    return ServoNode(cfg, servo, colour="BGR", log=log)
