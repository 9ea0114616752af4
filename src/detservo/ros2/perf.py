"""``detservo perf ros2``: what the node over DDS adds to a control cycle.

One pick (``pick:C-BS:output`` from start 3 of ``paper-100``, profile ideal) with the
simulated robot in a second process and participant, lockstep over loopback DDS
(:mod:`~detservo.ros2.simrobot`), the node in this process:

- *node overhead per cycle*: the node's wall time per cycle from taking the samples
  (deserialization) to its last write (serialization), less ``VisualServo.step`` and
  the detector: what the ROS 2 layer adds; median and 95th percentile over the cycles;
- *round trip per cycle*: the robot's wall time from its first write of a cycle to the
  node's state reply, less the same step and detector time (transport both ways);
- *pick time over DDS minus detservo sim*: the simulated time to Done, seconds (0: the
  same attempt).

With the oracle (the robot publishes the detections) and, unless ``quick``, with the
shipped model on the rendered frames (the robot publishes 640x480 rgb8 images; run
from the repository root, where ``export/ssdlite-rcll.onnx`` is).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import threading
from pathlib import Path

import numpy as np

from detservo.perf import PerfRow

TASK, START = "pick:C-BS:output", 3
MODEL = Path("export/ssdlite-rcll.onnx")  # the shipped model, from the repository root


def measure(model: str = "external", domain: int | None = None) -> dict:
    """One pick over DDS; the figures of the module doc (ms, s)."""
    from detservo.ros2.config import load_node_config
    from detservo.ros2.dds import loopback_config, node_endpoints, spin
    from detservo.ros2.node import build_node
    from detservo.ros2.simrobot import robot_process
    from detservo.sim.attempt import run_sim
    from detservo.sim.profile import load_profile

    os.environ.setdefault("CYCLONEDDS_URI", loopback_config())
    domain = domain if domain is not None else 150 + os.getpid() % 80
    cfg = load_node_config()
    node = build_node(cfg, model=model, log=lambda line: None, threads=1)
    ends = node_endpoints(cfg, domain)
    stop, batches = threading.Event(), []
    thread = threading.Thread(target=spin, args=(node, ends, stop, None, batches), daemon=True)
    thread.start()
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    frames = model != "external"
    robot = ctx.Process(
        target=robot_process, args=(queue, TASK, START, domain), kwargs={"frames": frames}
    )
    robot.start()
    try:
        kind, log = queue.get(timeout=300)
    finally:
        robot.join(10)
        stop.set()
        thread.join(5)
    if kind != "ok":
        from detservo.errors import DetservoError

        raise DetservoError(f"DDS pick failed: {log}")
    ref, _ = run_sim(
        "oracle" if model == "external" else model, TASK, START, profile=load_profile("ideal")
    )
    n = min(len(batches), len(node.step_s), len(log["cycle_wall_s"]))
    inner = np.array(node.step_s[:n])
    if frames:
        inner = inner + np.array(node.detect_s[:n])
    overhead = 1e3 * (np.array(batches[:n]) - inner)
    round_trip = 1e3 * (np.array(log["cycle_wall_s"][:n]) - inner)
    return {
        "cycles": n,
        "overhead_ms_median": float(np.median(overhead)),
        "overhead_ms_p95": float(np.percentile(overhead, 95)),
        "round_trip_ms_median": float(np.median(round_trip)),
        "step_ms_median": float(1e3 * np.median(node.step_s[:n])),
        "pick_s_dds": log["time_s"],
        "pick_s_sim": ref.time_s,
        "success": bool(log["success"] and ref.success),
    }


def run(quick: bool = False) -> list[PerfRow]:
    rows = []
    runs = [("oracle", "external")]
    if not quick and MODEL.exists():
        runs.append(("ssdlite-rcll.onnx", str(MODEL)))
    for label, model in runs:
        r = measure(model)
        what = f"{label}; {r['cycles']} cycles of one pick, loopback DDS, 1 thread"
        rows += [
            PerfRow(
                "ros2",
                f"node overhead per cycle, median ({label})",
                r["overhead_ms_median"],
                "ms",
                1,
                f"take + convert + write, less step and detector; p95 "
                f"{r['overhead_ms_p95']:.2f} ms; {what}",
            ),
            PerfRow(
                "ros2",
                f"robot round trip per cycle, median ({label})",
                r["round_trip_ms_median"],
                "ms",
                1,
                f"robot's writes to the node's state, less step and detector; {what}",
            ),
            PerfRow(
                "ros2",
                f"pick time over DDS minus detservo sim ({label})",
                r["pick_s_dds"] - r["pick_s_sim"],
                "s",
                1,
                f"{r['pick_s_dds']:.3f} s vs {r['pick_s_sim']:.3f} s simulated; "
                f"{'both Done' if r['success'] else 'NOT both Done'}",
            ),
        ]
    return rows
