"""The node's logic without a network: what it makes of each message, bad ones included."""

import json
import math

import cv2
import numpy as np
import pytest

pytest.importorskip("cyclonedds", reason="the ros2 extra (pip install .[ros2])")

from detservo.errors import ConfigError
from detservo.ros2 import msgs as m
from detservo.ros2.config import load_node_config
from detservo.ros2.node import (
    ServoNode,
    decode_compressed,
    decode_detections,
    decode_image,
    encode_detections,
)
from detservo.servo.api import RCLL_CLASSES, VisualServo
from detservo.servo.tracking import Detection

TASK = json.dumps({"task": "pick:C-BS:output", "machine": [-1.5, 1.475, 0.0]})
JOINTS = ("gripper_x", "gripper_y", "gripper_z")


class Lines(list):
    def __call__(self, line: str) -> None:
        assert "\n" not in line
        self.append(line)


def make_node(detector=None):
    servo = VisualServo(classes=RCLL_CLASSES, detector=detector)
    log = Lines()
    node = ServoNode(load_node_config(), servo, colour="RGB", log=log)
    calls = []
    step = servo.step

    def recording_step(t, pose, grip, **kw):
        calls.append((t, pose, grip, kw))
        return step(t, pose, grip, **kw)

    servo.step = recording_step
    return node, log, calls


def odometry(t: float, x=0.0, y=0.0, yaw=0.0) -> m.Odometry:
    pose = m.Pose(m.Point(x, y, 0.0), m.yaw_quaternion(yaw))
    return m.Odometry(m.Header(m.stamp(t), "odom"), "base_link", m.PoseWithCovariance(pose))


def joints(pos=(0.1, 0.0, 0.05), names=JOINTS) -> m.JointState:
    return m.JointState(m.Header(), list(names), list(pos))


def roles(out) -> list[str]:
    return [r for r, _ in out]


def started(detector=None):
    node, log, calls = make_node(detector)
    node.receive("task", m.String(TASK))
    node.receive("joint_states", joints())
    return node, log, calls


# ---------------------------------------------------------------- config
def test_shipped_config_loads_with_ros_types():
    cfg = load_node_config()
    assert cfg.topics.cmd_vel.name == "cmd_vel" and cfg.topics.cmd_vel.qos == "reliable"
    assert cfg.topics.image.qos == "sensor"
    assert set(cfg.roles("in")) >= {"image", "compressed_image", "odometry", "task"}


def test_config_overlay_and_refusals(tmp_path):
    p = tmp_path / "my.yaml"
    p.write_text("topics:\n  cmd_vel: {name: robotino/cmd_vel}\n", encoding="utf-8")
    cfg = load_node_config(p)
    assert cfg.topics.cmd_vel.name == "robotino/cmd_vel"
    assert cfg.topics.cmd_vel.type == "geometry_msgs/msg/Twist"  # the rest from the default
    p.write_text("topics:\n  odometry: {type: nav_msgs/msg/Path}\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"my.yaml: topics.odometry.type: 'nav_msgs/msg/Path'"):
        load_node_config(p)
    p.write_text("topics:\n  camera: {name: x}\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"unknown key 'topics\.camera'"):
        load_node_config(p)
    p.write_text("topics:\n  cmd_vel: {qos: fast}\n", encoding="utf-8")
    with pytest.raises(ConfigError, match="qos"):
        load_node_config(p)
    p.write_text("topics:\n  odometry: {name: ''}\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"topics\.odometry\.name: empty"):
        load_node_config(p)


# ---------------------------------------------------------------- task requests
@pytest.mark.parametrize(
    "text",
    [
        "not: [valid",
        "[1, 2]",
        json.dumps({"task": "pick:C-BS:output"}),
        json.dumps({"task": "pick:C-BS:output", "machine": [0, 0]}),
        json.dumps({"task": "pick:C-BS:output", "machine": [0, "a", 0]}),
        json.dumps({"task": "pick-C-BS", "machine": [0, 0, 0]}),
        json.dumps({"task": "fly:C-BS:output", "machine": [0, 0, 0]}),
        json.dumps({"task": "pick:C-BS:roof", "machine": [0, 0, 0]}),
        json.dumps({"task": "pick:C-BS:output", "machine": [0, 0, 0], "speed": 2}),
        '{"task": "pick:C-BS:output", "machine": [NaN, 0, 0]}',
    ],
)
def test_malformed_task_request_is_rejected_and_the_node_goes_on(text):
    node, log, _calls = make_node()
    out = node.receive("task", m.String(text))
    assert roles(out) == ["state"]
    assert json.loads(out[0][1].data)["state"] == "Rejected"
    assert len(log) == 1 and log[0].startswith("rejected task message: ")
    node.receive("joint_states", joints())
    assert node.receive("odometry", odometry(0.0)) == []  # no task: no cycle
    node.receive("task", m.String(TASK))
    out = node.receive("odometry", odometry(0.1))
    assert roles(out)[-1] == "state"
    assert json.loads(out[-1][1].data)["state"] == "Search"


def test_task_the_servo_cannot_start_is_rejected_at_the_cycle():
    node, log, _ = make_node()
    node.servo.classes = [c for c in RCLL_CLASSES if c.name != "workpiece"]
    node.receive("task", m.String(TASK))
    node.receive("joint_states", joints())
    out = node.receive("odometry", odometry(0.0))
    assert roles(out) == ["state"] and json.loads(out[0][1].data)["state"] == "Rejected"
    assert log[-1].startswith("rejected task: ") and "no class 'workpiece'" in log[-1]
    assert node.receive("odometry", odometry(0.1)) == []  # idle, not crashed


# ---------------------------------------------------------------- images
def image_msg(frame: np.ndarray, encoding: str, pad: int = 0, t: float = 1.25) -> m.Image:
    h, w, _ = frame.shape
    rows = np.zeros((h, 3 * w + pad), np.uint8)
    rows[:, : 3 * w] = frame.reshape(h, 3 * w)
    return m.Image(m.Header(m.stamp(t), "camera"), h, w, encoding, 0, 3 * w + pad, rows.tobytes())


def test_image_rows_with_padding_and_channel_order():
    rgb = np.random.default_rng(0).integers(0, 256, (5, 7, 3), dtype=np.uint8)
    np.testing.assert_array_equal(decode_image(image_msg(rgb, "rgb8", pad=3), "RGB"), rgb)
    np.testing.assert_array_equal(decode_image(image_msg(rgb, "rgb8"), "BGR"), rgb[:, :, ::-1])
    bgr = rgb[:, :, ::-1]
    np.testing.assert_array_equal(decode_image(image_msg(bgr, "bgr8", pad=1), "RGB"), rgb)


def test_compressed_png_decodes_to_the_frame():
    rgb = np.random.default_rng(1).integers(0, 256, (6, 4, 3), dtype=np.uint8)
    _ok, png = cv2.imencode(".png", rgb[:, :, ::-1])
    msg = m.CompressedImage(m.Header(), "png", png.tobytes())
    np.testing.assert_array_equal(decode_compressed(msg, "RGB"), rgb)


@pytest.mark.parametrize(
    "role,msg,why",
    [
        ("image", m.Image(m.Header(), 2, 2, "mono16", 0, 4, bytes(8)), "encoding 'mono16'"),
        ("image", m.Image(m.Header(), 4, 4, "rgb8", 0, 12, bytes(20)), "does not fit"),
        ("compressed_image", m.CompressedImage(m.Header(), "jpeg", b"junk"), "decoded"),
        ("joint_states", joints(names=("a", "b", "c")), "no gripper_x"),
        ("joint_states", m.JointState(m.Header(), list(JOINTS), [0.0]), "3 names but 1"),
        ("nav_status", m.String("lost"), "nav status"),
    ],
)
def test_bad_message_is_logged_and_dropped(role, msg, why):
    node, log, calls = started()
    assert node.receive(role, msg) == []
    assert len(log) == 2 and log[1].startswith(f"rejected {role} message: ") and why in log[1]
    out = node.receive("odometry", odometry(0.0))
    assert roles(out)[-1] == "state"  # the node still cycles
    assert calls[-1][3]["detections"] == []


def test_frame_is_detected_and_stamped_with_its_exposure():
    frames = []

    def detector(frame):
        frames.append(frame)
        return [((10.0, 20.0, 50.0, 44.0), 0, 0.8)]

    node, _log, calls = started(detector)
    node.receive("odometry", odometry(0.0))
    rgb = np.full((48, 64, 3), (200, 100, 50), np.uint8)
    node.receive("image", image_msg(rgb, "bgr8", t=0.02))
    node.receive("image", image_msg(rgb, "rgb8", t=0.05))  # newer: the older one is dropped
    out = node.receive("odometry", odometry(0.066))
    assert len(frames) == 1
    np.testing.assert_array_equal(frames[0], rgb)  # rgb8 in, the detector's RGB order
    assert abs(calls[-1][3]["frame_time"] - 0.05) < 1e-9
    dets = dict(out)["detections"]
    assert m.seconds(dets.header.stamp) == pytest.approx(0.05, abs=1e-9)
    assert dets.header.frame_id == "camera"
    d = dets.detections[0]
    assert (d.bbox.center.position.x, d.bbox.center.position.y) == (30.0, 32.0)
    assert (d.bbox.size_x, d.bbox.size_y) == (40.0, 24.0)
    assert d.results[0].hypothesis.class_id == "workpiece"
    out = node.receive("odometry", odometry(0.132))  # no new frame: no detections
    assert "detections" not in roles(out) and calls[-1][3]["frame_time"] is None


def test_odometry_pose_and_thinning():
    node, _, calls = started()
    node.receive("odometry", odometry(1.0, 0.5, -0.25, 3.0))
    assert calls[-1][1][:2] == (0.5, -0.25) and calls[-1][1][2] == pytest.approx(3.0)
    np.testing.assert_array_equal(calls[-1][2], [0.1, 0.0, 0.05])
    assert node.receive("odometry", odometry(1.02)) == []  # 20 ms later: not a cycle yet
    assert node.receive("odometry", odometry(1.066)) != []
    assert len(calls) == 2


def test_commands_follow_the_servo_output():
    node, _, _ = started()
    out = dict(node.receive("odometry", odometry(0.0)))
    state = json.loads(out["state"].data)
    assert state["state"] == "Search" and state["t"] == 0.0
    goal = out["nav_goal"]  # Search: the navigation owns the base, no cmd_vel
    assert "cmd_vel" not in out and goal.header.frame_id == "odom"
    assert (goal.pose.position.x, goal.pose.position.y) == pytest.approx(node.servo.search_goal[:2])
    assert m.quaternion_yaw(goal.pose.orientation) == pytest.approx(node.servo.search_goal[2])
    cmd = out["gripper_command"]
    assert cmd.name == list(JOINTS)
    assert cmd.position == pytest.approx(list(node.servo.robot.gripper.home))
    out = dict(node.receive("odometry", odometry(0.066)))
    assert "nav_goal" not in out  # the same goal is not sent again


def test_external_detections_round_trip_and_unknown_class():
    dets = [Detection((1.5, 2.0, 30.25, 40.0), 2, 0.75), Detection((0.0, 0.0, 8.0, 8.0), 0, 0.5)]
    msg = encode_detections(dets, [c.name for c in RCLL_CLASSES], 3.5, "camera")
    back = decode_detections(msg, [c.name for c in RCLL_CLASSES])
    for a, b in zip(back, dets, strict=True):
        assert a.class_id == b.class_id and a.score == b.score
        np.testing.assert_allclose(a.box, b.box, atol=1e-12)
    msg.detections[0].results[0].hypothesis.class_id = "robot"
    node, log, _ = started()
    assert node.receive("detections_in", msg) == []
    assert "detection class 'robot'" in log[-1]
    msg.detections[0].results[0].hypothesis.class_id = "workpiece"
    msg.detections[0].bbox.size_x = math.nan
    assert node.receive("detections_in", msg) == []
    assert "not a finite box" in log[-1]


def test_a_detector_that_raises_is_logged_and_the_node_goes_on():
    def detector(frame):
        raise RuntimeError("model crashed\nwith a second line")

    node, log, calls = started(detector)
    node.receive("image", image_msg(np.zeros((4, 4, 3), np.uint8), "rgb8", t=0.0))
    assert node.receive("odometry", odometry(0.0)) == []
    assert log[-1] == "failed on odometry message (RuntimeError: model crashed); the node goes on"
    out = node.receive("odometry", odometry(0.066))  # no frame this time: a normal cycle
    assert roles(out)[-1] == "state" and calls[-1][3]["detections"] == []
