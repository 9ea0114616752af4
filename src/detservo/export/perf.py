"""``detservo perf`` rows for exported models: inferences/s at 1 and 2 threads, fp32 and INT8.

Models: every ``export/*.onnx`` with a card (the shipped models). Where there are none
(a fresh checkout), a randomly initialised SSDlite 320 (the fast tier) is exported to a
temporary folder and quantised on seeded noise frames: the speed of a graph depends on
its architecture and input size, not on its weights (except through the number of boxes
that pass the score threshold into NMS, which an untrained model inflates).
Per model and thread count: the frame -> detections call (a 640 x 480 RGB frame,
preprocessing, onnxruntime, postprocessing) and the graph alone, medians after warm-up.
For the SSD tier also both graph layouts (``ssd-raw`` + numpy NMS vs torchvision's full
graph with NMS inside), the measurement behind the choice stated in the card.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from detservo.perf import PerfRow, median_time

EXPORT_DIR = Path("export")


def _frame(seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (480, 640, 3), dtype=np.uint8)


def _rows_for(path: Path, label: str, repeats: int, threads_list=(1, 2)) -> list[PerfRow]:
    from detservo.export.runtime import OnnxModel

    rows = []
    frame = _frame()
    for threads in threads_list:
        m = OnnxModel(path, threads=threads)
        x = m.preprocess(frame, "RGB")
        total = median_time(lambda m=m: m(frame, "RGB"), repeats=repeats, warmup=5)
        model = median_time(lambda m=m, x=x: m.run_graph(x), repeats=repeats, warmup=5)
        detail = (
            f"{path.name} ({m.graph}, {m.width}x{m.height}), 640x480 frame, score > "
            f"{m.score_threshold}; graph alone {1 / model:.1f}/s"
        )
        rows.append(PerfRow("export", f"{label} inferences/s", 1 / total, "1/s", threads, detail))
    return rows


def _toy_fast_tier(tmp: Path) -> dict[str, Path]:
    """Random-init SSDlite exported both ways, and INT8 (see module docstring)."""
    import torch

    from detservo.export.onnx_export import export_checkpoint, trace_to_onnx
    from detservo.export.quantize import quantize_export
    from detservo.training.checkpoint import save_checkpoint
    from detservo.training.registry import build_model

    torch.manual_seed(0)
    name = "ssdlite320_mobilenet_v3_large"
    model = build_model(name, 3, 320)
    ckpt = tmp / "weights" / "best.pt"
    save_checkpoint(
        ckpt,
        {
            "model": model.state_dict(),
            "model_name": name,
            "num_classes": 3,
            "input_size": 320,
            "recipe": {"val_score_threshold": 0.001, "max_detections": 100},
            "spec": {"name": "toy", "classes": [{"name": n} for n in ("a", "b", "c")]},
        },
    )
    fast = tmp / "fast.onnx"
    export_checkpoint(ckpt, fast)
    frames = tmp / "calib"
    frames.mkdir()
    from detservo.datasets.imageio import write_image

    for k in range(8):
        write_image(frames / f"{k}.png", _frame(k + 1))
    quantize_export(fast, frames, measure_speed=False)
    full = tmp / "fast-fullgraph.onnx"
    model.eval()
    trace_to_onnx(model, "torchvision-full", 320, 320, full)
    return {"fast": fast, "fast-int8": tmp / "fast-int8.onnx", "full": full}


def _full_graph_rows(path: Path, repeats: int) -> list[PerfRow]:
    """torchvision's whole SSD graph (NMS inside) on 2 threads, pre/post included."""
    import cv2
    import onnxruntime as ort

    from detservo.export.runtime import session_options

    s = ort.InferenceSession(str(path), session_options(2), providers=["CPUExecutionProvider"])
    frame = _frame()

    def run():
        x = cv2.resize(frame.astype(np.float32) / 255, (320, 320)).transpose(2, 0, 1)
        s.run(None, {"images": np.ascontiguousarray(x)})

    t = median_time(run, repeats=repeats, warmup=5)
    return [
        PerfRow(
            "export",
            "fast, torchvision full graph (NMS inside) inferences/s",
            1 / t,
            "1/s",
            2,
            "the alternative to ssd-raw + numpy NMS; same frame and pre-processing",
        )
    ]


def run(quick: bool) -> list[PerfRow]:
    repeats = 10 if quick else 50
    shipped = sorted(p for p in EXPORT_DIR.glob("*.onnx") if p.with_suffix(".json").is_file())
    rows: list[PerfRow] = []
    if shipped:
        for p in shipped:
            rows += _rows_for(p, p.stem, repeats)
        return rows
    with tempfile.TemporaryDirectory() as tmp:
        paths = _toy_fast_tier(Path(tmp))
        rows += _rows_for(paths["fast"], "fast (toy weights) fp32", repeats)
        rows += _rows_for(paths["fast-int8"], "fast (toy weights) int8", repeats)
        rows += _full_graph_rows(paths["full"], repeats)
    return rows
