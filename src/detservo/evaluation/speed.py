"""Inferences per second on the CPU at batch 1: what the robot pays per frame, and the model alone.

ips = 1 / median(t_frame), t_frame the wall time of one frame -> detections call
(preprocessing, the model, postprocessing), over ``repeats`` >= 50 runs after
``warmup`` runs; ``model_ips`` likewise for the network alone on a prepared input.
The thread count is set on the runtime (onnxruntime intra-op threads, or
``torch.set_num_threads``) and reported with the CPU's name.
"""

from __future__ import annotations

import os

import numpy as np

from detservo.perf import cpu_name, median_time

OPERATING_SCORE = 0.25
"""Speed is measured at the robot's score threshold (the card's default), not the eval floor:
the low-score tail AP needs would make NMS, not the network, the cost."""
REPEATS = 50
WARMUP = 5


def measure_ips(
    runner, frame_rgb: np.ndarray, repeats: int = REPEATS, warmup: int = WARMUP
) -> dict:
    floor = runner.score_threshold
    runner.set_score_threshold(OPERATING_SCORE)
    try:
        total = median_time(lambda: runner.detect(frame_rgb), repeats=repeats, warmup=warmup)
        model = median_time(runner.model_only(frame_rgb), repeats=repeats, warmup=warmup)
    finally:
        runner.set_score_threshold(floor)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    return {
        "ips": 1.0 / total,
        "model_ips": 1.0 / model,
        "threads": runner.threads,
        "cpu": cpu_name(),
        "repeats": repeats,
        "warmup": warmup,
        "frame": [int(frame_rgb.shape[1]), int(frame_rgb.shape[0])],
        "load_average_1min": load,
        "score_threshold": OPERATING_SCORE,
        "runtime": "onnxruntime" if runner.kind == "onnx" else "torch",
    }
