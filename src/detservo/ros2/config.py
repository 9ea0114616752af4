"""The node's topics, frames and QoS: ``resources/ros2/node.yaml`` with a user's file
laid over it (mappings merge key by key), strict keys (:mod:`detservo.config`).

Each topic has a role; the role fixes the message type (:data:`ROLE_TYPES`) and whether
the node reads or writes it. A topic's ``type`` must be its role's, so that a file
naming another type (or an unknown one) is refused with the key named.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from detservo.config import from_dict, read_yaml
from detservo.errors import ConfigError
from detservo.resources import shipped

#: role -> (ROS 2 type, "in" or "out")
ROLE_TYPES: dict[str, tuple[str, str]] = {
    "image": ("sensor_msgs/msg/Image", "in"),
    "compressed_image": ("sensor_msgs/msg/CompressedImage", "in"),
    "detections_in": ("vision_msgs/msg/Detection2DArray", "in"),
    "odometry": ("nav_msgs/msg/Odometry", "in"),
    "joint_states": ("sensor_msgs/msg/JointState", "in"),
    "nav_status": ("std_msgs/msg/String", "in"),
    "task": ("std_msgs/msg/String", "in"),
    "cmd_vel": ("geometry_msgs/msg/Twist", "out"),
    "nav_goal": ("geometry_msgs/msg/PoseStamped", "out"),
    "gripper_command": ("sensor_msgs/msg/JointState", "out"),
    "fingers": ("std_msgs/msg/String", "out"),
    "detections": ("vision_msgs/msg/Detection2DArray", "out"),
    "target_pose": ("geometry_msgs/msg/PoseStamped", "out"),
    "state": ("std_msgs/msg/String", "out"),
    "result": ("std_msgs/msg/String", "out"),
}

#: inputs a name "" may turn off
OPTIONAL_ROLES = ("image", "compressed_image", "detections_in", "nav_status")


@dataclass(frozen=True)
class TopicSpec:
    name: str
    type: str
    qos: Literal["sensor", "reliable"]


@dataclass(frozen=True)
class Topics:
    image: TopicSpec
    compressed_image: TopicSpec
    detections_in: TopicSpec
    odometry: TopicSpec
    joint_states: TopicSpec
    nav_status: TopicSpec
    task: TopicSpec
    cmd_vel: TopicSpec
    nav_goal: TopicSpec
    gripper_command: TopicSpec
    fingers: TopicSpec
    detections: TopicSpec
    target_pose: TopicSpec
    state: TopicSpec
    result: TopicSpec


@dataclass(frozen=True)
class Frames:
    odom: str
    camera: str


@dataclass(frozen=True)
class NodeConfig:
    topics: Topics
    frames: Frames
    gripper_joints: tuple[str, str, str]

    def roles(self, direction: str) -> dict[str, TopicSpec]:
        """The topics the node reads (``"in"``) or writes (``"out"``), off ones left out."""
        return {
            role: getattr(self.topics, role)
            for role, (_t, d) in ROLE_TYPES.items()
            if d == direction and getattr(self.topics, role).name
        }


def _merge(base: Any, over: Any) -> Any:
    if isinstance(base, Mapping) and isinstance(over, Mapping):
        out = dict(base)
        for k, v in over.items():
            out[k] = _merge(base[k], v) if k in base else v
        return out
    return copy.deepcopy(over)


def default_config_path() -> Path:
    return shipped("ros2") / "node.yaml"


def load_node_config(source: str | Path | Mapping | None = None) -> NodeConfig:
    """The shipped config with ``source`` (a YAML path or a mapping) laid over it."""
    data = read_yaml(default_config_path())
    where = str(default_config_path())
    if source is not None:
        over = source if isinstance(source, Mapping) else (read_yaml(source) or {})
        where = "<dict>" if isinstance(source, Mapping) else str(source)
        if not isinstance(over, Mapping):
            raise ConfigError(f"expected a mapping, got {type(over).__name__}", where=where)
        data = _merge(data, over)
    cfg = from_dict(NodeConfig, data, where=where)
    for role, (ros_type, _d) in ROLE_TYPES.items():
        spec: TopicSpec = getattr(cfg.topics, role)
        if spec.type != ros_type:
            raise ConfigError(
                f"topics.{role}.type: {spec.type!r} is not the role's type (it is {ros_type})",
                where=where,
            )
        if not spec.name and role not in OPTIONAL_ROLES:
            raise ConfigError(f"topics.{role}.name: empty (the node needs it)", where=where)
        if spec.name.startswith("rt/") or any(c in spec.name for c in " \t#"):
            raise ConfigError(
                f"topics.{role}.name: {spec.name!r} is not a ROS 2 topic name", where=where
            )
    if len(set(cfg.gripper_joints)) != 3:
        raise ConfigError(f"gripper_joints: three different names, got {cfg.gripper_joints}")
    return cfg
