"""The node on Cyclone DDS: one participant, a reader or writer per topic role.

Topics are ``rt/<name>`` with the ROS 2 type names of :mod:`~detservo.ros2.msgs`, so a
ROS 2 graph on ``rmw_cyclonedds_cpp`` in the same domain sees the node's topics as its
own (``ros2 topic list``, ``ros2 topic echo /servo/state``). QoS per topic:
``sensor`` = best effort, keep last 5; ``reliable`` = reliable, keep last 10; both
volatile (the profiles ROS 2 calls sensor data and default).

Samples taken in one wake-up are handled in the order their writers wrote them (the
samples' source timestamps), so that a robot that writes its joint state, its frame
and then its odometry has the cycle see all three.

:func:`loopback_config` is a Cyclone configuration (``CYCLONEDDS_URI``) that keeps a
domain on 127.0.0.1 with multicast off and the local host as the unicast peer: what the
tests and benchmarks use, and what a container without multicast needs.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterable

from cyclonedds.core import (
    InstanceState,
    Policy,
    Qos,
    ReadCondition,
    SampleState,
    ViewState,
    WaitSet,
)
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from detservo.ros2.config import ROLE_TYPES, NodeConfig
from detservo.ros2.msgs import MESSAGES, dds_topic
from detservo.ros2.node import ServoNode

QOS = {
    "sensor": Qos(
        Policy.Reliability.BestEffort, Policy.History.KeepLast(5), Policy.Durability.Volatile
    ),
    "reliable": Qos(
        Policy.Reliability.Reliable(duration(seconds=1)),
        Policy.History.KeepLast(10),
        Policy.Durability.Volatile,
    ),
}


def loopback_config(max_participants: int = 20) -> str:
    """A ``CYCLONEDDS_URI`` value: loopback only, no multicast, unicast discovery of the
    participants on this host (participant indices 0..``max_participants``)."""
    return (
        "<CycloneDDS><Domain Id='any'><General>"
        "<Interfaces><NetworkInterface address='127.0.0.1'/></Interfaces>"
        "<AllowMulticast>false</AllowMulticast></General>"
        "<Discovery><ParticipantIndex>auto</ParticipantIndex>"
        f"<MaxAutoParticipantIndex>{max_participants}</MaxAutoParticipantIndex>"
        "<Peers><Peer Address='127.0.0.1'/></Peers></Discovery>"
        "</Domain></CycloneDDS>"
    )


class Endpoints:
    """Readers of ``read_roles`` and writers of ``write_roles`` (roles of ``cfg``) on one
    participant of ``domain_id``."""

    def __init__(
        self, cfg: NodeConfig, domain_id: int, read_roles: Iterable[str], write_roles: Iterable[str]
    ):
        self.participant = DomainParticipant(domain_id)
        self.readers: dict[str, DataReader] = {}
        self.writers: dict[str, DataWriter] = {}
        self.waitset = WaitSet(self.participant)
        self.undecodable: dict[str, int] = {}  # role -> takes that failed to deserialize
        topics: dict[str, Topic] = {}
        for role in list(read_roles) + list(write_roles):
            spec = getattr(cfg.topics, role)
            if spec.name not in topics:
                cls = MESSAGES[ROLE_TYPES[role][0]]
                topics[spec.name] = Topic(self.participant, dds_topic(spec.name), cls)
        for role in read_roles:
            spec = getattr(cfg.topics, role)
            reader = DataReader(self.participant, topics[spec.name], qos=QOS[spec.qos])
            self.readers[role] = reader
            mask = SampleState.NotRead | ViewState.Any | InstanceState.Any
            self.waitset.attach(ReadCondition(reader, mask))
        for role in write_roles:
            spec = getattr(cfg.topics, role)
            self.writers[role] = DataWriter(self.participant, topics[spec.name], qos=QOS[spec.qos])

    def wait(self, timeout_s: float) -> None:
        """Until a reader has data or ``timeout_s`` has passed."""
        self.waitset.wait(duration(seconds=timeout_s))

    def take(self) -> list[tuple[str, object]]:
        """Every sample waiting, ``(role, message)``, in the order they were written."""
        got = []
        for k, (role, reader) in enumerate(self.readers.items()):
            try:
                samples = reader.take(N=256)
            except Exception:  # a sample this type cannot deserialize: counted, dropped
                self.undecodable[role] = self.undecodable.get(role, 0) + 1
                continue
            for s in samples:
                info = getattr(s, "sample_info", None)
                if info is not None and info.valid_data:
                    got.append((info.source_timestamp, k, role, s))
        got.sort(key=lambda g: (g[0], g[1]))
        return [(role, s) for _ts, _k, role, s in got]

    def publish(self, role: str, msg) -> None:
        self.writers[role].write(msg)

    def matched(self) -> bool:
        """Every reader has a writer and every writer a reader (the peer is discovered)."""
        return all(r.get_matched_publications() for r in self.readers.values()) and all(
            w.get_matched_subscriptions() for w in self.writers.values()
        )

    def wait_matched(self, timeout_s: float) -> bool:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.matched():
                return True
            time.sleep(0.01)
        return self.matched()


def node_endpoints(cfg: NodeConfig, domain_id: int) -> Endpoints:
    return Endpoints(cfg, domain_id, cfg.roles("in"), cfg.roles("out"))


def spin(
    node: ServoNode,
    ends: Endpoints,
    stop: threading.Event | None = None,
    until: float | None = None,
    cycle_s: list[float] | None = None,
):
    """Hand every sample to ``node`` and publish what it returns, until ``stop`` is set
    or the monotonic time ``until`` passes. ``cycle_s``: gets the wall time (s) from
    taking the samples to the last write, of each wake-up that ran a cycle."""
    stop = stop or threading.Event()
    while not stop.is_set() and (until is None or time.monotonic() < until):
        ends.wait(0.1)
        t0 = time.perf_counter()
        cycled = False
        for role, msg in ends.take():
            for out_role, out_msg in node.receive(role, msg):
                cycled = cycled or out_role == "state"
                if out_role in ends.writers:
                    ends.publish(out_role, out_msg)
        if cycled and cycle_s is not None:
            cycle_s.append(time.perf_counter() - t0)
