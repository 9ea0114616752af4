"""The same node on rclpy, for a machine with ROS 2 installed (``detservo ros2
--transport rclpy``, or ``auto`` when ``rclpy`` imports).

A thin adapter: one subscription or publisher per role of the config, with the ROS
install's own message classes (``sensor_msgs.msg.Image`` ...); each message is copied
field by field into the dataclass of :mod:`~detservo.ros2.msgs` (same names, same
order) for :class:`~detservo.ros2.node.ServoNode`, and the node's messages back.
``rclpy`` is imported only here, only when this transport runs; nothing else needs it.

What is tested where: the DDS wire (type names, CDR bytes, topics, QoS) and the node
over Cyclone DDS, in this repository; of this adapter, :func:`from_ros` on rosbags'
messages (the same field names as rclpy's); :func:`to_ros` and :func:`spin_rclpy` run
only where rclpy exists and are not exercised by the test suite.
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util

from cyclonedds.idl import IdlStruct

from detservo.ros2.config import ROLE_TYPES, NodeConfig
from detservo.ros2.msgs import MESSAGES
from detservo.ros2.node import ServoNode


def rclpy_available() -> bool:
    return importlib.util.find_spec("rclpy") is not None


def struct_of(annotation) -> type | None:
    """The message class of a field (or of a sequence field's elements), else None."""
    meta = getattr(annotation, "__metadata__", ())
    inner = meta[0].subtype if meta and hasattr(meta[0], "subtype") else annotation
    return inner if isinstance(inner, type) and issubclass(inner, IdlStruct) else None


def from_ros(msg, cls: type):
    """The :mod:`~detservo.ros2.msgs` value of rclpy message ``msg``."""
    kwargs = {}
    for f in dataclasses.fields(cls):
        v = getattr(msg, f.name)
        sub = struct_of(f.type)
        if sub is not None and isinstance(v, list | tuple):
            kwargs[f.name] = [from_ros(x, sub) for x in v]
        elif sub is not None:
            kwargs[f.name] = from_ros(v, sub)
        elif f.name == "data" and not isinstance(v, str):
            kwargs[f.name] = bytes(v)
        elif isinstance(v, str | int | float):
            kwargs[f.name] = v
        else:  # array.array, numpy arrays, lists of numbers or strings
            kwargs[f.name] = v.tolist() if hasattr(v, "tolist") else list(v)
    return cls(**kwargs)


def to_ros(value, ros_cls: type):
    """The rclpy message of class ``ros_cls`` holding ``value``."""
    msg = ros_cls()
    for f in dataclasses.fields(value):
        v = getattr(value, f.name)
        sub = struct_of(f.type)
        if sub is not None and isinstance(v, list):
            setattr(msg, f.name, [to_ros(x, _ros_class_of(sub)) for x in v])
        elif sub is not None:
            setattr(msg, f.name, to_ros(v, _ros_class_of(sub)))
        else:
            setattr(msg, f.name, v)
    return msg


def _ros_class_of(cls: type) -> type:
    pkg, _msg, _dds, name = cls.__idl_typename__.split("::")
    return getattr(importlib.import_module(f"{pkg}.msg"), name.rstrip("_"))


def spin_rclpy(node: ServoNode, cfg: NodeConfig, domain_id: int, duration_s: float | None = None):
    """Run ``node`` as the rclpy node ``detservo_servo`` until shutdown (or ``duration_s``)."""
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

    qos = {
        "sensor": qos_profile_sensor_data,
        "reliable": QoSProfile(
            depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
        ),
    }
    rclpy.init(domain_id=domain_id)
    ros = rclpy.create_node("detservo_servo")
    pubs = {}
    for role, spec in cfg.roles("out").items():
        pubs[role] = ros.create_publisher(_ros_type(role), spec.name, qos[spec.qos])

    def handler(role: str):
        cls = MESSAGES[ROLE_TYPES[role][0]]

        def on_message(msg) -> None:
            for out_role, out_msg in node.receive(role, from_ros(msg, cls)):
                if out_role in pubs:
                    pubs[out_role].publish(to_ros(out_msg, _ros_type(out_role)))

        return on_message

    for role, spec in cfg.roles("in").items():
        ros.create_subscription(_ros_type(role), spec.name, handler(role), qos[spec.qos])
    try:
        if duration_s is None:
            rclpy.spin(ros)
        else:
            end = ros.get_clock().now().nanoseconds + int(duration_s * 1e9)
            while rclpy.ok() and ros.get_clock().now().nanoseconds < end:
                rclpy.spin_once(ros, timeout_sec=0.1)
    finally:
        ros.destroy_node()
        rclpy.shutdown()


def _ros_type(role: str) -> type:
    pkg, _msg, name = ROLE_TYPES[role][0].split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)
