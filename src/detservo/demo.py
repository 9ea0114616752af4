"""The main job (``./run demo``): the whole pipeline as far as it exists, end to end.

Today: generate a labelled dataset, import it, validate it, look at it (stats
and preview), split it, export it. Each step is the ``detservo`` command a user
would type, printed before it runs; everything lands under ``out/demo/``.
"""

from __future__ import annotations

import shutil
import sys
import time
from pathlib import Path

from detservo.cli import main as detservo


def step(*args: object) -> None:
    argv = [str(a) for a in args]
    print(f"\n$ detservo {' '.join(argv)}", flush=True)
    code = detservo(argv)
    if code != 0:
        print(f"demo: step failed with exit code {code}", file=sys.stderr)
        sys.exit(code)


def run(out: Path = Path("out/demo")) -> None:
    t0 = time.perf_counter()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    from detservo.datasets.toy import write_toy_darknet

    obj = write_toy_darknet(out / "darknet-src", n=200, seed=0)
    print(f"generated a 200-image darknet dataset (AlexeyAB layout) at {obj}")
    ds = out / "dataset"
    step("data", "import", obj, "--format", "darknet", "--out", ds)
    step("data", "validate", ds, "--json", out / "validate.json")
    step("data", "split", ds, "--val", "0.1", "--test", "0.1", "--seed", "0")
    step("data", "stats", ds, "--plot", out / "stats.png")
    step("data", "preview", ds, "--split", "train", "--n", "12", "--out", out / "preview.png")
    step("data", "export", ds, "--format", "yolo", "--out", out / "yolo")
    step("data", "export", ds, "--format", "coco", "--out", out / "coco")
    print(f"\ndemo done in {time.perf_counter() - t0:.1f} s. Written:")
    for path in (
        ds,
        out / "validate.json",
        out / "stats.png",
        out / "preview.png",
        out / "yolo",
        out / "coco",
    ):
        print(f"  {path}")


if __name__ == "__main__":
    run(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out/demo"))
