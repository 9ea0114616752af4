"""Servo benchmarks: triangulation and one control cycle of VisualServo (no rendering,
no detector: the boxes are given), single thread, pure Python + numpy."""

from __future__ import annotations

import numpy as np

from detservo.export import SHIPPED_MODEL
from detservo.geometry.planar import compose
from detservo.geometry.triangulate import triangulate
from detservo.perf import PerfRow, median_time
from detservo.servo.api import VisualServo

K = np.array([[618.43, 0.0, 312.16], [0.0, 618.43, 235.06], [0.0, 0.0, 1.0]])
BOX = np.array([290.0, 240.0, 350.0, 300.0])


def run(quick: bool = False) -> list[PerfRow]:
    n = 200 if quick else 2000
    repeats = 3 if quick else 5
    rows = []
    for method in ("paper", "exact"):

        def tri(method=method):
            for _ in range(n):
                triangulate(BOX, K, 0.04, 0.025, method=method)

        t = median_time(tri, repeats=repeats, warmup=1)
        rows.append(
            PerfRow(
                "servo",
                f"triangulate ({method}, workpiece)",
                n / t,
                "calls/s",
                1,
                f"{n} calls per run; median of {repeats}",
            )
        )
        face = lambda method=method: [  # noqa: E731
            triangulate(BOX, K, 0.03, 0.02, method=method, alpha=0.3, depth=0.03) for _ in range(n)
        ]
        t = median_time(face, repeats=repeats, warmup=1)
        rows.append(
            PerfRow(
                "servo",
                f"triangulate ({method}, 3D face label)",
                n / t,
                "calls/s",
                1,
                f"{n} calls per run; median of {repeats}",
            )
        )

    machine = (-1.5, 1.475, 0.0)
    pose = compose(machine, (-0.665, 0.0, 0.0))
    dets = [(BOX, 0, 0.9), (BOX + 40, 0, 0.8), (BOX - 30, 1, 0.9)]
    cycles = n // 4

    def loop():
        sv = VisualServo()
        sv.start("pick:C-BS:output", machine, 0.0)
        for i in range(cycles):
            sv.step(i / 15, pose, (0.0, 0.0, 0.03), detections=dets)

    t = median_time(loop, repeats=repeats, warmup=1)
    rows.append(
        PerfRow(
            "servo",
            "VisualServo.step (3 boxes, no detector)",
            cycles / t,
            "cycles/s",
            1,
            f"{cycles} cycles per run: track + targets + control + sequencing; median of {repeats}",
        )
    )
    rows += closed_loop_rows(quick)
    return rows


def _closed_loop_rate(detector, render: bool, cycles: int, repeats: int, replay: bool = False):
    """Frames/s of the simulator's cycle: (render +) detect + VisualServo.step + robot
    motion, over the first ``cycles`` cycles of pick:C-BS:output from start 6 (the set-up
    of the world is not timed). ``replay``: the timed runs get the frames the untimed
    first run rendered, cycle by cycle (the run is seeded, so it repeats itself: each
    replayed frame's camera pose is checked against the one it was rendered at), which
    leaves what a robot runs per frame: detect + control, and the simulated motion."""
    import statistics
    import time

    from detservo.servo.sim import SimConfig, Simulation

    class Recording(Simulation):
        def render_frame(self):
            res = super().render_frame()
            frames.append((self.camera_pose(), res))
            return res

    class Replaying(Simulation):
        _served = 0

        def render_frame(self):
            pose, res = frames[self._served]
            if not np.allclose(pose, self.camera_pose(), atol=1e-9):
                raise RuntimeError(f"replayed run left the recorded one at cycle {self._served}")
            self._served += 1
            return res

    dt = 0.066
    cfg = SimConfig(t_max=(cycles - 1) * dt + 1e-6, render=render)
    frames: list = []
    times = []
    for k in range(repeats + 1):  # the first run warms up (render caches, ONNX session)
        cls = (Replaying if k else Recording) if replay else Simulation
        sim = cls("pick:C-BS:output", (-2.5, 1.5, 0.0), cfg=cfg, seed=0, detector=detector)
        t0 = time.perf_counter()
        n = len(sim.run().trace)
        if k:
            times.append((time.perf_counter() - t0) / n)
    return 1.0 / statistics.median(times)


def closed_loop_rows(quick: bool = False) -> list[PerfRow]:
    """The closed-loop rate with the oracle (analytic and on rendered frames) and, when
    ``DETSERVO_PERF_MODEL`` names an exported model (.onnx with its card), with it."""
    import os

    cycles = 60 if quick else 200
    repeats = 2 if quick else 3
    note = f"{cycles} cycles of pick:C-BS:output (Search..Grasp), 640x480; median of {repeats}"
    rows = [
        PerfRow(
            "servo",
            "closed loop, oracle (analytic boxes, no render)",
            _closed_loop_rate("oracle", False, cycles, repeats),
            "frames/s",
            1,
            "detect + control + robot; " + note,
        ),
        PerfRow(
            "servo",
            "closed loop, oracle on rendered frames",
            _closed_loop_rate("oracle", True, cycles, repeats),
            "frames/s",
            1,
            "render + labels + control + robot; " + note,
        ),
    ]
    # the shipped model unless another is named; the rows need no model to exist
    model = os.environ.get("DETSERVO_PERF_MODEL") or str(SHIPPED_MODEL)
    if os.path.isfile(model):
        from detservo.servo.detector import Detector

        name = f"closed loop, exported model {os.path.basename(model)}"
        for replay in (False, True):
            for threads in (1, 2):
                det = Detector(model, colour="RGB", threads=threads)
                detect = f"ONNX detect ({threads} onnxruntime threads)"
                how = (
                    f"{detect} + control + robot on the frames a first run rendered "
                    "(no render: the robot's share); "
                    if replay
                    else f"render + {detect} + control; "
                )
                rate = _closed_loop_rate(det, True, cycles, repeats, replay=replay)
                label = name + (", frames replayed" if replay else "")
                rows.append(PerfRow("servo", label, rate, "frames/s", threads, how + note))
    return rows
