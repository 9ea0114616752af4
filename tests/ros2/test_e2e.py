"""A pick over DDS: the simulated robot in its own process and participant, the node in
this one, loopback only; the attempt runs to Done through the topics alone and in the
time ``detservo sim`` takes from the same start."""

import multiprocessing as mp
import os
import random
import threading
from pathlib import Path

import pytest

pytest.importorskip("cyclonedds", reason="the ros2 extra (pip install .[ros2])")

from detservo.ros2.config import load_node_config
from detservo.ros2.dds import loopback_config, node_endpoints, spin
from detservo.ros2.node import build_node
from detservo.ros2.simrobot import robot_process
from detservo.servo.robot import load_robot
from detservo.sim.attempt import run_sim
from detservo.sim.profile import load_profile

TASK, START = "pick:C-BS:output", 3
MODEL = Path(__file__).resolve().parents[2] / "export" / "ssdlite-rcll.onnx"
DT = load_robot().base.control_period_s


@pytest.fixture
def domain(monkeypatch):
    """A DDS domain of this test alone, on loopback (no multicast)."""
    monkeypatch.setenv("CYCLONEDDS_URI", loopback_config())
    return random.Random(os.getpid() ^ id(monkeypatch)).randrange(1, 230)


def pick_over_dds(domain: int, latency_s: float, model: str = "external"):
    cfg = load_node_config()
    node = build_node(cfg, model=model, log=lambda line: None, threads=1)
    seen = []  # (t, frame_time) of each servo step
    step = node.servo.step

    def recording_step(t, *args, **kwargs):
        seen.append((t, kwargs.get("frame_time")))
        return step(t, *args, **kwargs)

    node.servo.step = recording_step
    ends = node_endpoints(cfg, domain)
    stop = threading.Event()
    thread = threading.Thread(target=spin, args=(node, ends, stop), daemon=True)
    thread.start()
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    robot = ctx.Process(
        target=robot_process,
        args=(queue, TASK, START, domain),
        kwargs={"latency_s": latency_s, "frames": model != "external"},
    )
    robot.start()
    try:
        kind, log = queue.get(timeout=120)
    finally:
        robot.join(10)
        if robot.is_alive():
            robot.kill()
        stop.set()
        thread.join(5)
    assert kind == "ok", log
    return log, seen


def reference(latency_s: float, model: str = "oracle"):
    prof = load_profile("ideal").with_latency(latency_s, True)
    res, _ = run_sim(model, TASK, START, profile=prof)
    return res


def assert_same_attempt(dds: dict, ref) -> None:
    assert ref.success and dds["success"], dds["outcome"]
    assert dds["outcome"] == ref.outcome == "picked"
    assert abs(dds["time_s"] - ref.time_s) <= DT + 1e-9
    got = [(tr["from"], tr["to"]) for tr in dds["transitions"]]
    assert got == [(tr["from"], tr["to"]) for tr in ref.transitions]
    for a, b in zip(dds["transitions"], ref.transitions, strict=True):
        assert abs(a["t"] - b["t"]) <= DT + 1e-9
    assert dds["node_result"]["success"] is True


def test_pick_over_dds_matches_sim(domain):
    dds, seen = pick_over_dds(domain, 0.0)
    assert_same_attempt(dds, reference(0.0))
    assert dds["cycles"] == len(seen)
    # every cycle had its frame (stamped with the cycle's own time)
    assert all(ft is not None and abs(ft - t) < 1e-6 for t, ft in seen)


def test_delayed_camera_is_triangulated_at_its_stamp(domain):
    latency = 0.2
    dds, seen = pick_over_dds(domain, latency)
    assert_same_attempt(dds, reference(latency))
    with_frame = [(t, ft) for t, ft in seen if ft is not None]
    # the first ceil(L / dt) cycles have no frame yet; then each frame is L old
    assert len(seen) - len(with_frame) == 4
    assert all(abs((t - ft) - latency) < 1e-6 for t, ft in with_frame)


@pytest.mark.slow
def test_pick_over_dds_on_camera_images_with_the_shipped_model(domain):
    """The robot publishes its rendered frames (sensor_msgs/Image, rgb8); the node runs
    export/ssdlite-rcll.onnx on them, as detservo sim --model does in-process."""
    dds, seen = pick_over_dds(domain, 0.0, model=str(MODEL))
    assert_same_attempt(dds, reference(0.0, str(MODEL)))
    assert all(ft is not None and abs(ft - t) < 1e-6 for t, ft in seen)
