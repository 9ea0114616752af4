"""The main job (``./run demo``): the whole pipeline as far as it exists, end to end.

Today: render a synthetic RCLL dataset, validate it, look at it (stats, preview,
augmentation preview), export it to darknet and import it back. Each step is the ``detservo`` command a user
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
    ds = out / "rcll-synth"
    step("data", "synth", "--out", ds, "--n", 200, "--seed", 0)
    step("data", "validate", ds, "--json", out / "validate.json")
    step("data", "stats", ds, "--plot", out / "stats.png")
    step("data", "preview", ds, "--split", "train", "--n", 12, "--out", out / "preview.png")
    step(
        "data",
        "preview",
        ds,
        "--split",
        "train",
        "--n",
        6,
        "--augment",
        "training/augment-synth.yaml",
        "--out",
        out / "augment-preview.png",
    )
    step("data", "export", ds, "--format", "darknet", "--out", out / "darknet")
    step(
        "data",
        "import",
        out / "darknet" / "obj.data",
        "--format",
        "darknet",
        "--out",
        out / "reimported",
    )
    print(f"\ndemo done in {time.perf_counter() - t0:.1f} s. Written:")
    outputs = (
        "rcll-synth",
        "validate.json",
        "stats.png",
        "preview.png",
        "augment-preview.png",
        "darknet",
        "reimported",
    )
    for name in outputs:
        print(f"  {out / name}")


if __name__ == "__main__":
    run(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("out/demo"))
