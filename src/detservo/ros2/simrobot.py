"""The simulated robot as a DDS participant: the other side of the node's topics.

:class:`RemoteServo` stands in for :class:`~detservo.servo.api.VisualServo` inside a
:class:`~detservo.sim.simulation.Simulation`: each cycle it publishes what the robot's
drivers would (the gripper's joint state, the frame's detections as an external
detector's ``detections_in`` stamped with the exposure time, the navigation status,
then the odometry stamped with the cycle time), waits for the node's ``state`` of that
cycle and hands the simulation what the node commanded on its topics: ``cmd_vel``, the
``goal_pose`` while the state is Search (the navigation owns the base), the
``gripper/command`` axes when one came, the ``fingers``. The simulated world moves on
only after the node has answered (lockstep), so the attempt runs as ``detservo sim``
runs it, whatever the machine's speed.

:func:`run_robot` builds the attempt ``detservo sim --model oracle`` builds (protocol,
start, seed, the ``ideal`` profile, ``latency_s``) and runs it over DDS.
"""

from __future__ import annotations

import json
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from detservo.errors import DetservoError
from detservo.ros2 import msgs as m
from detservo.ros2.config import NodeConfig
from detservo.ros2.dds import Endpoints
from detservo.ros2.node import encode_detections
from detservo.servo.api import RCLL_CLASSES, ServoOutput
from detservo.servo.tracking import Detection

ROBOT_WRITES = ("joint_states", "detections_in", "nav_status", "odometry", "task")
ROBOT_READS = ("cmd_vel", "nav_goal", "gripper_command", "fingers", "state", "result")


@dataclass
class _Transition:
    data: dict

    def to_json(self) -> dict:
        return self.data


class RemoteServo:
    """The servo on the far side of the topics (module doc); ``reply_timeout_s``: how
    long a cycle waits for the node's state before the attempt is abandoned."""

    def __init__(self, cfg: NodeConfig, ends: Endpoints, reply_timeout_s: float = 10.0):
        self.cfg = cfg
        self.ends = ends
        self.reply_timeout_s = reply_timeout_s
        self.names = [c.name for c in RCLL_CLASSES]
        self.goal = None
        self.gripper_target: np.ndarray | None = None
        self.result: dict | None = None
        self.cycle_wall_s: list[float] = []
        self.frames: deque = deque()  # (exposure time, rgb) of frames on their way
        self.sim = None  # the Simulation, for the exposure time of a frame

    def detect(self, rgb: np.ndarray) -> list:
        """Keep the frame for the cycle it reaches the servo in (no detections here)."""
        self.frames.append((self.sim.world_time, rgb))
        return []

    def start(self, task, T_odom_machine, t: float) -> None:
        req = {"task": str(task), "machine": [float(v) for v in T_odom_machine]}
        self.ends.publish("task", m.String(json.dumps(req)))

    @property
    def transitions(self) -> list[_Transition]:
        return [_Transition(d) for d in (self.result or {}).get("transitions", [])]

    def step(
        self, t, odom_pose, gripper_position, detections=(), nav_status="active", frame_time=None
    ):
        t0 = time.perf_counter()
        stamp = m.stamp(t)
        joints = m.JointState(
            m.Header(stamp, ""),
            list(self.cfg.gripper_joints),
            [float(v) for v in gripper_position],
        )
        self.ends.publish("joint_states", joints)
        rgb = self._arrived_frame(frame_time)
        if rgb is not None:
            self.ends.publish("image", image_message(rgb, frame_time, self.cfg))
        elif frame_time is not None:
            dets = [Detection.coerce(d) for d in detections]
            self.ends.publish(
                "detections_in",
                encode_detections(dets, self.names, frame_time, self.cfg.frames.camera),
            )
        self.ends.publish("nav_status", m.String(nav_status))
        x, y, yaw = (float(v) for v in odom_pose)
        odom = m.Odometry(
            m.Header(stamp, self.cfg.frames.odom),
            "base_link",
            m.PoseWithCovariance(m.Pose(m.Point(x, y, 0.0), m.yaw_quaternion(yaw))),
        )
        self.ends.publish("odometry", odom)
        out = self._reply(t)
        self.cycle_wall_s.append(time.perf_counter() - t0)
        return out

    def _arrived_frame(self, frame_time: float | None) -> np.ndarray | None:
        """The kept frame exposed at ``frame_time``; the older ones are dropped."""
        rgb = None
        while self.frames and frame_time is not None and self.frames[0][0] <= frame_time + 1e-9:
            rgb = self.frames.popleft()[1]
        return rgb

    def _reply(self, t: float) -> ServoOutput:
        cmd, fingers, sent, state = np.zeros(3), None, False, None
        end = time.monotonic() + self.reply_timeout_s
        while state is None or (state["finished"] and self.result is None):
            if time.monotonic() > end:
                raise DetservoError(f"no state from the node for the cycle at {t:.3f} s")
            self.ends.wait(0.05)
            for role, msg in self.ends.take():
                if role == "cmd_vel":
                    cmd = np.array([msg.linear.x, msg.linear.y, msg.angular.z])
                elif role == "nav_goal":
                    p = msg.pose
                    self.goal = (p.position.x, p.position.y, m.quaternion_yaw(p.orientation))
                elif role == "gripper_command":
                    pos = dict(zip(msg.name, msg.position, strict=True))
                    self.gripper_target = np.array([pos[j] for j in self.cfg.gripper_joints])
                    sent = True
                elif role == "fingers":
                    fingers = msg.data
                elif role == "result":
                    self.result = json.loads(msg.data)
                elif role == "state":
                    s = json.loads(msg.data)
                    if "t" in s and abs(s["t"] - t) < 1e-6:
                        state = s
        est = state["estimate"]
        return ServoOutput(
            t=t,
            state=state["state"],
            reason=state["reason"],
            step=state["step"],
            base_velocity=cmd,
            nav_goal=self.goal if state["state"] == "Search" else None,
            gripper_target=None if self.gripper_target is None else self.gripper_target.copy(),
            gripper_send=sent,
            fingers=fingers,
            finished=state["finished"],
            success=state["success"],
            estimate=None if est is None else np.array(est),
            measured=state["measured"],
            frame_skipped=state["frame_skipped"],
        )


def image_message(rgb: np.ndarray, t: float, cfg: NodeConfig) -> m.Image:
    h, w, _ = rgb.shape
    header = m.Header(m.stamp(t), cfg.frames.camera)
    return m.Image(header, h, w, "rgb8", 0, 3 * w, np.ascontiguousarray(rgb).tobytes())


def run_robot(
    task: str,
    start: int,
    domain_id: int,
    config: dict | None = None,
    seed: int = 0,
    protocol: str = "paper-100",
    latency_s: float = 0.0,
    discovery_timeout_s: float = 20.0,
    frames: bool = False,
) -> dict:
    """One ``detservo sim`` attempt with the servo over DDS; returns the sim log (no
    trace) with ``wall_s`` and ``cycle_wall_s`` (per cycle, publish to reply).
    ``frames``: publish rendered camera frames for a node that runs a model (``detservo
    sim --model MODEL.onnx``); else the oracle's detections (``--model oracle``)."""
    from detservo.ros2.config import load_node_config
    from detservo.scene.layout import load_layout
    from detservo.servo.robot import load_robot
    from detservo.sim.bench import _with_faults, bench_config, load_protocol
    from detservo.sim.profile import load_profile
    from detservo.sim.simulation import Simulation

    cfg = load_node_config(config)
    writes = (*ROBOT_WRITES, "image") if frames else ROBOT_WRITES
    ends = Endpoints(cfg, domain_id, ROBOT_READS, writes)
    if not ends.wait_matched(discovery_timeout_s):
        raise DetservoError(f"no servo node found in DDS domain {domain_id}")
    time.sleep(0.3)  # the node's side of the discovery completes too
    proto = load_protocol(protocol)
    layout = load_layout(proto.layout)
    profile = load_profile("ideal").with_latency(latency_s, True)
    sim_cfg, _faults = _with_faults(bench_config(), profile, seed, layout)
    sim = Simulation(
        task,
        tuple(proto.starts[start]),
        layout=layout,
        robot=load_robot(None),
        cfg=sim_cfg,
        seed=seed,
        detector=(lambda rgb: []) if frames else "oracle",  # frames: the node detects
        start_index=start,
    )
    remote = RemoteServo(cfg, ends)
    remote.sim = sim
    sim.controller = remote
    t0 = time.perf_counter()
    res = sim.run()
    wall = time.perf_counter() - t0
    out = res.to_json()
    out.pop("trace")
    out["cycles"] = len(res.trace)
    out["wall_s"] = wall
    out["cycle_wall_s"] = remote.cycle_wall_s
    out["node_result"] = remote.result
    return out


def robot_process(queue, *args, **kwargs) -> None:
    """:func:`run_robot` for a ``multiprocessing`` child: puts ``("ok", log)`` or
    ``("error", one line)`` on ``queue``."""
    try:
        queue.put(("ok", run_robot(*args, **kwargs)))
    except Exception as exc:  # the parent reports it; a child's traceback is lost
        queue.put(("error", f"{type(exc).__name__}: {exc}"))
