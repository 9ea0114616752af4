"""Scene benchmarks: renderer frames/s on one core, labels and effects, synth images/s.

The "typical gripper-camera view" is a set of scenes drawn by the synth sampler
(the shipped ``rcll-synth.yaml`` defaults: the target machine, the layout's other
machines, workpieces, distractors) at 640 x 480; the world is built once per
scene and rendered repeatedly, as the servo simulator does.
"""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from detservo.geometry.camera import paper_camera
from detservo.perf import PerfRow, median_time
from detservo.scene.effects import EffectsConfig, apply_effects
from detservo.scene.labels import compute_labels
from detservo.scene.layout import load_layout
from detservo.scene.render import render
from detservo.scene.sampling import SceneConfig, ViewConfig, sample_scene


def _scenes(k: int):
    layouts = [load_layout("paper-evaluation"), load_layout("grasping-challenge")]
    return [
        sample_scene(
            np.random.default_rng(np.random.SeedSequence([123, i])),
            layouts,
            paper_camera(),
            SceneConfig(),
            ViewConfig(),
        )
        for i in range(k)
    ]


def run(quick: bool = False) -> list[PerfRow]:
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        rows = _run(quick)
    finally:
        cv2.setNumThreads(threads)
    return rows


def _run(quick: bool) -> list[PerfRow]:
    k = 4 if quick else 16
    repeats = 3 if quick else 7
    scenes = _scenes(k)
    render_t, cpu_t, label_t, fx_t = [], [], [], []
    for s in scenes:
        frame = lambda s=s: render(s.world, s.camera, s.settings)  # noqa: E731
        render_t.append(median_time(frame, repeats, 1))
        cpu_t.append(median_time(frame, repeats, 0, clock=time.process_time))
        r = render(s.world, s.camera, s.settings)
        label_t.append(median_time(lambda s=s, r=r: compute_labels(r, s.world, 0.25), repeats, 1))
        rng = np.random.default_rng(0)
        fx_t.append(
            median_time(lambda r=r, rng=rng: apply_effects(r.rgb, rng, EffectsConfig()), repeats, 1)
        )
    load = os.getloadavg()[0]
    t = statistics.median(render_t)
    detail = (
        f"640x480 rgb+depth+ids, {k} synth views, median of {repeats} each; "
        f"slowest view {1 / max(render_t):.1f} fps; load average {load:.1f}"
    )
    rows = [PerfRow("scene", "render (gripper view)", 1.0 / t, "frames/s", 1, detail)]
    tc = statistics.median(cpu_t)
    detail = f"same views, process CPU time per frame (wall time counts waits for a shared core); slowest {1 / max(cpu_t):.1f} fps"
    rows.append(
        PerfRow("scene", "render (gripper view), CPU time", 1.0 / tc, "frames/s", 1, detail)
    )
    rows.append(
        PerfRow("scene", "labels", statistics.median(label_t) * 1e3, "ms/frame", 1, f"{k} views")
    )
    rows.append(
        PerfRow(
            "scene",
            "image effects",
            statistics.median(fx_t) * 1e3,
            "ms/frame",
            1,
            "exposure, WB, blur, noise, JPEG",
        )
    )

    from detservo.datasets.synth import synthesize

    n = 24 if quick else 200
    with tempfile.TemporaryDirectory(prefix="detservo-bench-") as tmp:
        t0 = time.perf_counter()
        synthesize(Path(tmp) / "synth", n, seed=0, workers=2, progress=False)
        wall = time.perf_counter() - t0
    rows.append(
        PerfRow(
            "scene",
            "data synth",
            n / wall,
            "images/s",
            2,
            f"{n} images, 2 worker processes, incl. start-up and writing",
        )
    )
    return rows
