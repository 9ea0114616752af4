"""The node's messages on the wire are ROS 2's: byte for byte what rosbags' CDR
serializer (an independent implementation of the Jazzy definitions) writes, and the
DDS type and topic names rmw_cyclonedds_cpp uses."""

import dataclasses
import math

import numpy as np
import pytest

pytest.importorskip("cyclonedds", reason="the ros2 extra (pip install .[ros2])")
pytest.importorskip("rosbags", reason="the ros2 extra (pip install .[ros2])")

from cyclonedds.idl import IdlStruct
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from detservo.ros2 import msgs as m
from detservo.ros2.rclpy_node import from_ros, struct_of

LONG = "x" * 70_000
UNICODE = "Wörkpiece ✓ 日本語 ☃"
INT32_MAX, UINT32_MAX = 2**31 - 1, 2**32 - 1
FLOATS = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, 5e-324]


@pytest.fixture(scope="module")
def store():
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name, text in m.VISION_MSGS.items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


def to_rosbags(value, store):
    """The rosbags message of the same contents as Cyclone struct ``value``."""
    cls = store.types[m.ros_type_name(type(value))]
    kwargs = {}
    for f in dataclasses.fields(value):
        v = getattr(value, f.name)
        if isinstance(v, IdlStruct):
            kwargs[f.name] = to_rosbags(v, store)
        elif isinstance(v, bytes):
            kwargs[f.name] = np.frombuffer(v, dtype=np.uint8)
        elif isinstance(v, list) and struct_of(f.type) is not None:
            kwargs[f.name] = [to_rosbags(x, store) for x in v]
        elif isinstance(v, list) and (not v or isinstance(v[0], float)):
            if f.name == "name":  # JointState.name: strings
                kwargs[f.name] = list(v)
            else:
                kwargs[f.name] = np.asarray(v, dtype=np.float64)
        else:
            kwargs[f.name] = v
    return cls(**kwargs)


def header(frame_id: str) -> m.Header:
    return m.Header(m.Time(INT32_MAX, 999_999_999), frame_id)


def pwc(values) -> m.PoseWithCovariance:
    cov = [values[k % len(values)] for k in range(36)]
    pose = m.Pose(m.Point(*values[:3]), m.Quaternion(*values[3:7]))
    return m.PoseWithCovariance(pose, cov)


def detection(n_results: int, text: str) -> m.Detection2D:
    results = [
        m.ObjectHypothesisWithPose(m.ObjectHypothesis(text, FLOATS[k % 7]), pwc(FLOATS))
        for k in range(n_results)
    ]
    box = m.BoundingBox2D(m.Pose2D(m.Point2D(math.nan, -math.inf), math.inf), 1e-300, 640.0)
    return m.Detection2D(header(text), results, box, text)


CASES = {
    "String-empty": m.String(""),
    "String-long": m.String(LONG),
    "String-unicode": m.String(UNICODE),
    "Twist": m.Twist(m.Vector3(*FLOATS[:3]), m.Vector3(*FLOATS[3:6])),
    "PoseStamped": m.PoseStamped(header(UNICODE), m.Pose(m.Point(*FLOATS[:3]))),
    "PoseStamped-empty": m.PoseStamped(),
    "Odometry": m.Odometry(
        header("odom"),
        UNICODE,
        pwc(FLOATS),
        m.TwistWithCovariance(m.Twist(m.Vector3(1.0, 2.0, 3.0)), [float(k) for k in range(36)]),
    ),
    "Image-empty": m.Image(),
    "Image-long": m.Image(
        header("cam"), UINT32_MAX, 7, "bgr8", 255, UINT32_MAX, bytes(range(256)) * 4000
    ),
    "Image-odd": m.Image(header(""), 1, 3, "rgb8", 1, 9, b"\x00\xff\x01"),  # padding after
    "CompressedImage": m.CompressedImage(header("cam"), "jpeg", b"\xff\xd8" + bytes(1001)),
    "CompressedImage-empty": m.CompressedImage(),
    "JointState": m.JointState(
        header("gripper"), ["gripper_x", UNICODE, "", LONG], FLOATS[:4], FLOATS, []
    ),
    "JointState-empty": m.JointState(),
    "Detection2DArray-empty": m.Detection2DArray(),
    "Detection2DArray": m.Detection2DArray(
        header("camera"), [detection(0, ""), detection(3, UNICODE), detection(1, LONG)]
    ),
    "Detection2DArray-long": m.Detection2DArray(
        header("camera"), [detection(2, f"workpiece{k}") for k in range(300)]
    ),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_cyclone_bytes_equal_rosbags_bytes(name, store):
    value = CASES[name]
    ours = bytes(value.serialize())
    ref = bytes(store.serialize_cdr(to_rosbags(value, store), m.ros_type_name(type(value))))
    assert ours[:4] == b"\x00\x01\x00\x00"  # CDR_LE, XCDR1
    assert ours == ref


@pytest.mark.parametrize("name", sorted(CASES))
def test_round_trip(name):
    value = CASES[name]
    back = type(value).deserialize(value.serialize())
    assert repr(back) == repr(value)  # repr: NaN compares unequal to itself


def test_every_message_type_is_covered():
    used = {m.ros_type_name(type(v)) for v in CASES.values()}
    assert set(m.MESSAGES) <= used


@pytest.mark.parametrize("ros_name", sorted(m.MESSAGES))
def test_type_names_are_rmw_cyclonedds_names(ros_name, store):
    cls = m.MESSAGES[ros_name]
    pkg, _, typ = ros_name.split("/")
    assert cls.__idl_typename__ == f"{pkg}::msg::dds_::{typ}_"
    assert ros_name in store.types  # a type ROS 2 (Jazzy, vision_msgs 4.1) defines
    # the field names and their order are the definition's
    ours = [f.name for f in dataclasses.fields(cls)]
    assert ours == [name for name, _ in store.fielddefs[ros_name][1]]


def test_nested_types_follow_the_definitions(store):
    seen, todo = set(), list(m.MESSAGES.values())
    while todo:
        cls = todo.pop()
        name = m.ros_type_name(cls)
        if name in seen:
            continue
        seen.add(name)
        assert [f.name for f in dataclasses.fields(cls)] == [
            n for n, _ in store.fielddefs[name][1]
        ], name
        todo += [struct_of(f.type) for f in dataclasses.fields(cls) if struct_of(f.type)]
    assert {"builtin_interfaces/msg/Time", "vision_msgs/msg/Pose2D"} <= seen


def test_topic_names_carry_the_rt_prefix():
    assert m.dds_topic("cmd_vel") == "rt/cmd_vel"
    assert m.dds_topic("/camera/image_raw") == "rt/camera/image_raw"


def test_stamp_round_trip():
    for t in (0.0, 0.066, 12.345678901, 1e6 + 0.5):
        assert abs(m.seconds(m.stamp(t)) - t) < 1e-9
    assert m.stamp(1.9999999999) == m.Time(2, 0)


@pytest.mark.parametrize("name", sorted(CASES))
def test_rclpy_adapter_reads_ros_messages_field_by_field(name, store):
    """rosbags' message objects have ROS 2's field names, as rclpy's do."""
    value = CASES[name]
    back = from_ros(to_rosbags(value, store), type(value))
    assert bytes(back.serialize()) == bytes(value.serialize())
