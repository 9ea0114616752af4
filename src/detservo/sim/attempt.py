"""What ``detservo sim`` does: one attempt, its JSON log, plots and optional video."""

from __future__ import annotations

import json
from pathlib import Path

from detservo.atomic import atomic_file
from detservo.errors import DetservoError
from detservo.servo.robot import load_robot
from detservo.sim.bench import _detector, bench_config, load_protocol
from detservo.sim.simulation import SimResult, Simulation


def run_sim(
    model: str,
    task: str,
    start: int = 0,
    seed: int = 0,
    out: Path | None = None,
    video: bool = False,
    method: str = "vs",
    protocol: str = "paper-100",
    miss: float = 0.0,
    noise_px: float = 0.0,
    false_positives: float = 0.0,
    slip: float = 0.0,
    render: bool = False,
    video_format: str = "mp4",
    robot: str | None = None,
    score: float | None = None,
    latency_s: float = 0.0,
    latency_compensation: bool = True,
) -> tuple[SimResult, list[Path]]:
    """Run one attempt from start pose ``start`` of ``protocol``; write into ``out``:
    ``sim.json`` (:meth:`~detservo.sim.simulation.SimResult.to_json`, with the per-cycle
    trace), ``trajectory.png``, ``errors.png``, ``states.png`` (with matplotlib) and with
    ``video`` ``camera.mp4`` (or ``.gif``). ``latency_s``: exposure to detections reaching
    the servo (:class:`~detservo.sim.simulation.SimConfig`)."""
    proto = load_protocol(protocol)
    if not 0 <= start < len(proto.starts):
        raise DetservoError(f"--start must be 0..{len(proto.starts) - 1}, got {start}")
    if video_format not in ("mp4", "gif"):
        raise DetservoError(f"video format must be mp4 or gif, got {video_format!r}")
    cfg = bench_config(
        miss,
        noise_px,
        false_positives,
        slip,
        render=render or video,
        latency_s=latency_s,
        latency_compensation=latency_compensation,
    )
    sink = None
    if video:
        if out is None:
            raise DetservoError("--video needs --out DIR")
        from detservo.sim.plots import VideoSink

        Path(out).mkdir(parents=True, exist_ok=True)
        sink = VideoSink(Path(out) / f"camera.{video_format}", fps=1.0 / 0.066)
    sim = Simulation(
        task,
        tuple(proto.starts[start]),
        layout=proto.layout,
        robot=load_robot(robot),
        cfg=cfg,
        seed=seed,
        detector=_detector(model, score),
        method=method,
        start_index=start,
        frame_sink=sink,
    )
    res = sim.run()
    paths: list[Path] = []
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        p = out / "sim.json"
        with atomic_file(p) as tmp:
            tmp.write_text(json.dumps(res.to_json(), indent=1), encoding="utf-8")
        paths.append(p)
        from detservo.sim.plots import plot_run

        paths += plot_run(res, sim.machine_poses, out)
        if sink is not None:
            v = sink.close()
            if v is not None:
                paths.append(v)
    return res, paths
