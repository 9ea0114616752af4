"""Servo benchmarks: triangulation and one control cycle of VisualServo (no rendering,
no detector: the boxes are given), single thread, pure Python + numpy."""

from __future__ import annotations

import numpy as np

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
    return rows
