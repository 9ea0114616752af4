"""The ROS 2 (Jazzy) messages the node speaks, as Cyclone DDS IDL structs.

Each class is the DDS type ``rosidl`` generates for a ``.msg`` file: the type name
``<pkg>::msg::dds_::<Type>_``, the fields in the file's order with its types
(``uint32`` -> ``types.uint32``, ``float64`` -> ``types.float64``, ``string`` -> ``str``,
``T[]`` -> ``types.sequence[T]``, ``uint8[]`` -> ``bytes``, ``float64[36]`` ->
``types.array[types.float64, 36]``). A ROS 2 graph on ``rmw_cyclonedds_cpp`` matches
topics by these names and reads the samples' CDR (XCDR1, little endian) as its own;
tests/ros2/test_wire.py checks the bytes against ``rosbags``' serializer of the
definitions (common_interfaces of Jazzy; vision_msgs 4.1, whose definitions
:data:`VISION_MSGS` holds).

Topic names on the wire carry the ``rt/`` prefix (:func:`dds_topic`). The annotations
are evaluated at class creation (no ``from __future__ import annotations``): Cyclone
resolves them as objects.
"""

import math
from dataclasses import dataclass, field

from cyclonedds.idl import IdlStruct
from cyclonedds.idl import types as t


def dds_topic(ros_name: str) -> str:
    """The DDS topic of ROS 2 topic ``ros_name`` (``cmd_vel`` -> ``rt/cmd_vel``)."""
    return "rt/" + ros_name.lstrip("/")


@dataclass
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: t.int32 = 0
    nanosec: t.uint32 = 0


@dataclass
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass
class String(IdlStruct, typename="std_msgs::msg::dds_::String_"):
    data: str = ""


@dataclass
class Vector3(IdlStruct, typename="geometry_msgs::msg::dds_::Vector3_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
class Point(IdlStruct, typename="geometry_msgs::msg::dds_::Point_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0


@dataclass
class Quaternion(IdlStruct, typename="geometry_msgs::msg::dds_::Quaternion_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0
    z: t.float64 = 0.0
    w: t.float64 = 1.0


@dataclass
class Pose(IdlStruct, typename="geometry_msgs::msg::dds_::Pose_"):
    position: Point = field(default_factory=Point)
    orientation: Quaternion = field(default_factory=Quaternion)


@dataclass
class PoseStamped(IdlStruct, typename="geometry_msgs::msg::dds_::PoseStamped_"):
    header: Header = field(default_factory=Header)
    pose: Pose = field(default_factory=Pose)


@dataclass
class PoseWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::PoseWithCovariance_"):
    pose: Pose = field(default_factory=Pose)
    covariance: t.array[t.float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Twist(IdlStruct, typename="geometry_msgs::msg::dds_::Twist_"):
    linear: Vector3 = field(default_factory=Vector3)
    angular: Vector3 = field(default_factory=Vector3)


@dataclass
class TwistWithCovariance(IdlStruct, typename="geometry_msgs::msg::dds_::TwistWithCovariance_"):
    twist: Twist = field(default_factory=Twist)
    covariance: t.array[t.float64, 36] = field(default_factory=lambda: [0.0] * 36)


@dataclass
class Odometry(IdlStruct, typename="nav_msgs::msg::dds_::Odometry_"):
    header: Header = field(default_factory=Header)
    child_frame_id: str = ""
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)
    twist: TwistWithCovariance = field(default_factory=TwistWithCovariance)


@dataclass
class Image(IdlStruct, typename="sensor_msgs::msg::dds_::Image_"):
    header: Header = field(default_factory=Header)
    height: t.uint32 = 0
    width: t.uint32 = 0
    encoding: str = ""
    is_bigendian: t.uint8 = 0
    step: t.uint32 = 0
    data: t.sequence[t.uint8] = b""  # bytes: see _octets_as_bytes


@dataclass
class CompressedImage(IdlStruct, typename="sensor_msgs::msg::dds_::CompressedImage_"):
    header: Header = field(default_factory=Header)
    format: str = ""
    data: t.sequence[t.uint8] = b""  # bytes: see _octets_as_bytes


@dataclass
class JointState(IdlStruct, typename="sensor_msgs::msg::dds_::JointState_"):
    header: Header = field(default_factory=Header)
    name: t.sequence[str] = field(default_factory=list)
    position: t.sequence[t.float64] = field(default_factory=list)
    velocity: t.sequence[t.float64] = field(default_factory=list)
    effort: t.sequence[t.float64] = field(default_factory=list)


@dataclass
class Point2D(IdlStruct, typename="vision_msgs::msg::dds_::Point2D_"):
    x: t.float64 = 0.0
    y: t.float64 = 0.0


@dataclass
class Pose2D(IdlStruct, typename="vision_msgs::msg::dds_::Pose2D_"):
    position: Point2D = field(default_factory=Point2D)
    theta: t.float64 = 0.0


@dataclass
class BoundingBox2D(IdlStruct, typename="vision_msgs::msg::dds_::BoundingBox2D_"):
    center: Pose2D = field(default_factory=Pose2D)
    size_x: t.float64 = 0.0
    size_y: t.float64 = 0.0


@dataclass
class ObjectHypothesis(IdlStruct, typename="vision_msgs::msg::dds_::ObjectHypothesis_"):
    class_id: str = ""
    score: t.float64 = 0.0


@dataclass
class ObjectHypothesisWithPose(
    IdlStruct, typename="vision_msgs::msg::dds_::ObjectHypothesisWithPose_"
):
    hypothesis: ObjectHypothesis = field(default_factory=ObjectHypothesis)
    pose: PoseWithCovariance = field(default_factory=PoseWithCovariance)


@dataclass
class Detection2D(IdlStruct, typename="vision_msgs::msg::dds_::Detection2D_"):
    header: Header = field(default_factory=Header)
    results: t.sequence[ObjectHypothesisWithPose] = field(default_factory=list)
    bbox: BoundingBox2D = field(default_factory=BoundingBox2D)
    id: str = ""


@dataclass
class Detection2DArray(IdlStruct, typename="vision_msgs::msg::dds_::Detection2DArray_"):
    header: Header = field(default_factory=Header)
    detections: t.sequence[Detection2D] = field(default_factory=list)


def _octets_as_bytes(cls: type, name: str) -> None:
    """Member ``name`` (``sequence<uint8>`` in the type's XTypes description, as ROS 2
    declares it) read and written as one block of ``bytes``: the wire format is the same
    (uint32 length, then the octets), but Cyclone's generic machine packs one Python int
    per octet, some ten milliseconds for a VGA frame. The machine swapped in is
    Cyclone's own for ``bytes`` (cyclonedds 11.0.1, pinned)."""
    from cyclonedds.idl._machinery import BytesMachine

    idl = cls.__idl__
    idl.populate()
    for machine in (idl.v1_machine, idl.v2_machine):
        machine.members_machines[name] = BytesMachine()


_octets_as_bytes(Image, "data")
_octets_as_bytes(CompressedImage, "data")

#: ROS 2 type name (``pkg/msg/Type``) -> class, every type the node reads or writes.
MESSAGES: dict[str, type] = {
    "std_msgs/msg/String": String,
    "geometry_msgs/msg/Twist": Twist,
    "geometry_msgs/msg/PoseStamped": PoseStamped,
    "nav_msgs/msg/Odometry": Odometry,
    "sensor_msgs/msg/Image": Image,
    "sensor_msgs/msg/CompressedImage": CompressedImage,
    "sensor_msgs/msg/JointState": JointState,
    "vision_msgs/msg/Detection2DArray": Detection2DArray,
}

#: vision_msgs 4.1.1 (ros-perception/vision_msgs, branch ros2; Jazzy's release), the
#: messages Detection2DArray is built of, comments left out.
VISION_MSGS: dict[str, str] = {
    "vision_msgs/msg/Point2D": "float64 x\nfloat64 y\n",
    "vision_msgs/msg/Pose2D": "vision_msgs/Point2D position\nfloat64 theta\n",
    "vision_msgs/msg/BoundingBox2D": "vision_msgs/Pose2D center\nfloat64 size_x\nfloat64 size_y\n",
    "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score\n",
    "vision_msgs/msg/ObjectHypothesisWithPose": (
        "ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose\n"
    ),
    "vision_msgs/msg/Detection2D": (
        "std_msgs/Header header\nObjectHypothesisWithPose[] results\n"
        "BoundingBox2D bbox\nstring id\n"
    ),
    "vision_msgs/msg/Detection2DArray": "std_msgs/Header header\nDetection2D[] detections\n",
}


def ros_type_name(cls: type) -> str:
    """``pkg/msg/Type`` of a message class (from its DDS type name)."""
    pkg, _msg, _dds, name = cls.__idl_typename__.split("::")
    return f"{pkg}/msg/{name.rstrip('_')}"


def stamp(t_s: float) -> Time:
    """``builtin_interfaces/Time`` of ``t_s`` seconds (nanoseconds rounded)."""
    ns = round(t_s * 1e9)
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def seconds(time: Time) -> float:
    """Seconds of a ``builtin_interfaces/Time``."""
    return time.sec + time.nanosec * 1e-9


def yaw_quaternion(yaw: float) -> Quaternion:
    """The rotation by ``yaw`` (rad) about z."""
    return Quaternion(0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def quaternion_yaw(q: Quaternion) -> float:
    """The heading (rad, about z) of a rotation: ``atan2(2 (w z + x y), 1 - 2 (y^2 + z^2))``."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
