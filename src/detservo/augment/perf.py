"""Augmentation benchmarks: augmented images/s on one core for the shipped recipes.

Images are 640 x 480 RGB held in memory (decoding is the dataset stage's row), five
boxes each; OpenCV is pinned to one thread and the work is single-threaded, so the
process CPU time is the time on one core: the row's value is images per CPU-second
(robust to other load on a shared machine); the detail adds the wall-clock rate from
:func:`detservo.perf.median_time`. Training must never wait for augmentation: the
target is at least 5x the training step's images/s.
"""

from __future__ import annotations

import time
from pathlib import Path

import cv2
import numpy as np

from detservo.augment.pipeline import augment_sample, build_pipeline
from detservo.errors import DetservoError
from detservo.perf import PerfRow, median_time

RECIPES = Path("training")
"""The recipes timed: a checkout's ``training/augment-*.yaml`` (``detservo perf`` runs from
the repository root)."""
# A typical SSDlite-320 CPU fine-tuning rate, images/s: the yardstick the augmentation
# rate is compared with (the training group of ``detservo perf`` measures the real one).
TRAINING_IMAGES_PER_S = (8.0, 11.0)


def _images(n: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        image = cv2.resize(rng.integers(0, 256, (30, 40, 3), dtype=np.uint8), (640, 480))
        x0 = rng.uniform(0, 560, 5)
        y0 = rng.uniform(0, 400, 5)
        boxes = np.stack([x0, y0, x0 + rng.uniform(20, 80, 5), y0 + rng.uniform(20, 80, 5)], axis=1)
        out.append((image, boxes, rng.integers(0, 3, 5)))
    return out


def run(quick: bool = False) -> list[PerfRow]:
    n = 16 if quick else 64
    repeats = 1 if quick else 5
    images = _images(n)
    threads_before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    rows = []
    try:
        for name in ("paper", "synth"):
            path = RECIPES / f"augment-{name}.yaml"
            if not path.is_file():
                raise DetservoError(
                    "the augment group times the recipes of a checkout: run detservo perf "
                    "from the repository root",
                    where=path,
                )
            pipeline = build_pipeline(path, seed=0, mean_rgb=(124.0, 116.0, 104.0))

            def once(pipeline=pipeline):
                for image, boxes, labels in images:
                    augment_sample(pipeline, image, boxes, labels)

            rate = n / median_time(once, repeats=repeats, warmup=1, clock=time.process_time)
            wall_rate = n / median_time(once, repeats=repeats, warmup=0)
            lo, hi = TRAINING_IMAGES_PER_S
            detail = (
                f"{path.name}, {n} images 640x480 in memory, 5 boxes; images per CPU-second, "
                f"median of {repeats} (wall clock: {wall_rate:.0f} images/s); "
                f"{rate / hi:.0f}-{rate / lo:.0f}x the ~{lo:.0f}-{hi:.0f} images/s of SSDlite-320 "
                "CPU training (an assumed figure, not measured here; target >= 5x)"
            )
            rows.append(PerfRow("augment", f"augment {name} recipe", rate, "images/s", 1, detail))
    finally:
        cv2.setNumThreads(threads_before)
    return rows
