"""The main job (``./run demo``): the shipped model, from test images to grasps.

1. render a small synthetic RCLL test set (a seed the shipped model never saw) and
   validate it;
2. evaluate the shipped fast-tier model (``export/ssdlite-rcll.onnx``) on it: its
   Table 1 row (AP per class at IoU 0.5 and 0.75, F1, mAP, inferences/s on the CPU),
   and draw its detections on a few frames;
3. one ``sim`` attempt, closed loop on the exported model, with video and plots;
4. a 20-attempt bench, visual servoing against the open-loop baseline.

Each step is the ``detservo`` command a user would type, printed before it runs;
everything lands under ``out/demo/``.
"""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

from detservo.cli import main as detservo
from detservo.errors import DetservoError
from detservo.export import SHIPPED_MODEL


def step(*args: object) -> None:
    argv = [str(a) for a in args]
    print(f"\n$ detservo {' '.join(argv)}", flush=True)
    t = time.perf_counter()
    code = detservo(argv)
    if code != 0:
        print(f"demo: step failed with exit code {code}", file=sys.stderr)
        sys.exit(code)
    print(f"  ({time.perf_counter() - t:.1f} s)", flush=True)


def run(out: Path = Path("out/demo"), model: Path = SHIPPED_MODEL) -> None:
    t0 = time.perf_counter()
    if not model.is_file() or not model.with_suffix(".json").is_file():
        raise SystemExit(f"error: {model}: the shipped model or its card is missing")
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    test = out / "rcll-test"
    step("data", "synth", "--out", test, "--n", 200, "--seed", 7, "--split", "test")
    step("data", "validate", test, "--json", out / "validate.json")
    step("eval", "--data", test, "--model", model, "--split", "test", "--out", out / "eval")
    frames = sorted((test / "images" / "test").glob("*.jpg"))[:6]
    step("predict", "--model", model, *frames, "--out", out / "predictions")
    step(
        "sim", "--model", model, "--task", "pick:C-BS:output", "--start", 3,
        "--video", "--out", out / "sim",
    )  # fmt: skip
    step(
        "bench", "--model", model, "--method", "both", "--attempts", 20,
        "--out", out / "bench",
    )  # fmt: skip
    print(f"\ndemo done in {time.perf_counter() - t0:.1f} s. Written:")
    outputs = {
        "rcll-test": "200 rendered test images with ground truth (seed 7)",
        "validate.json": "the test set's validation report",
        "eval": "Table 1 row: metrics.json, table, PR curves, confusion matrix",
        "predictions": "the shipped model's detections drawn on 6 frames",
        "sim": "one closed-loop attempt: sim.json, plots, camera video",
        "bench": "20 attempts, visual servoing vs open loop: table, attempts.csv, figure",
    }
    for name, what in outputs.items():
        print(f"  {out / name}: {what}")


if __name__ == "__main__":
    try:
        run(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out/demo"))
    except DetservoError as exc:
        raise SystemExit(f"error: {exc}") from None
