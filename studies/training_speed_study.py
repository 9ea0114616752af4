"""How fast does the fast tier train here, and which settings make it fastest?

Runs the real training loop (``detservo train``: data loading, augmentation, the model
step, the loss, the weight average) for ``--steps`` optimiser steps of one epoch per
setting, one setting changed at a time from the recipe, and reads the epoch's images/s
from the run's ``train_log.jsonl`` (images / wall time of the epoch's steps, DataLoader
start included; validation and model building are not). The settings:

- the recipe as it is (run first and again last, to show how much the host drifted);
- ``precision: bf16`` (autocast) instead of fp32;
- ``channels_last: false`` (NCHW) instead of channels-last;
- ``workers: 0`` and ``workers: 1`` DataLoader processes instead of the recipe's;
- ``OMP_WAIT_POLICY=PASSIVE`` and ``=ACTIVE`` (OpenMP threads sleep, or spin, between
  parallel regions) in the training process's environment.

Random initial weights (``weights: none``): the step costs the same as from the shipped
model, without unfolding the ONNX file first. Each setting runs ``--rounds`` times,
interleaved with the others, and the table gives the median.

    python studies/training_speed_study.py --data datasets/arms-train \
        --recipe studies/configs/design-arms/long.yaml --steps 30 --out runs/train-speed.json
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

SETTINGS = {
    "recipe": ({}, {}),
    "bf16": ({"precision": "bf16"}, {}),
    "channels first": ({"channels_last": False}, {}),
    "workers 0": ({"workers": 0}, {}),
    "workers 1": ({"workers": 1}, {}),
    "OMP passive": ({}, {"OMP_WAIT_POLICY": "PASSIVE"}),
    "OMP active": ({}, {"OMP_WAIT_POLICY": "ACTIVE"}),
}


def variant_recipe(base: Path, overrides: dict, folder: Path) -> Path:
    """The base recipe with ``overrides``, random weights and its augment path made
    absolute, written into ``folder``."""
    recipe = yaml.safe_load(base.read_text(encoding="utf-8"))
    if isinstance(recipe.get("augment"), str):
        recipe["augment"] = str((base.parent / recipe["augment"]).resolve())
    recipe |= {"weights": "none", **overrides}
    path = folder / "recipe.yaml"
    path.write_text(yaml.safe_dump(recipe), encoding="utf-8")
    return path


def images_per_s(data: Path, recipe: Path, steps: int, env: dict, folder: Path) -> float:
    """Train one epoch of ``steps`` steps with ``recipe``; the epoch's images/s."""
    out = folder / "run"
    detservo = Path(sys.executable).parent / "detservo"  # the environment's console script
    cmd = [str(detservo), "train", "--data", str(data), "--recipe"]
    cmd += [str(recipe), "--out", str(out), "--epochs", "1", "--max-steps", str(steps)]
    done = subprocess.run(cmd, env={**os.environ, **env}, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"training failed ({' '.join(cmd)}):\n{done.stderr[-2000:]}")
    for line in (out / "train_log.jsonl").read_text(encoding="utf-8").splitlines():
        event = json.loads(line)
        if event.get("event") == "epoch":
            return float(event["images_per_s"])
    raise SystemExit(f"no epoch in {out / 'train_log.jsonl'}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=Path("datasets/arms-train"))
    ap.add_argument("--recipe", type=Path, default=Path("studies/configs/design-arms/long.yaml"))
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--rounds", type=int, default=1)
    ap.add_argument(
        "--settings",
        nargs="+",
        choices=list(SETTINGS),
        default=list(SETTINGS),
        help="the settings to run (default all)",
    )
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    order = [*a.settings, "recipe"]  # the recipe again last: the host's drift
    rates: dict[str, list[float]] = {name: [] for name in order}
    for r in range(a.rounds):
        for name in order:
            overrides, env = SETTINGS[name]
            with tempfile.TemporaryDirectory() as tmp:
                recipe = variant_recipe(a.recipe, overrides, Path(tmp))
                ips = images_per_s(a.data, recipe, a.steps, env, Path(tmp))
            rates[name].append(ips)
            print(f"round {r + 1} {name}: {ips:.2f} images/s", flush=True)
    batch = yaml.safe_load(a.recipe.read_text(encoding="utf-8")).get("batch_size")
    table = {
        name: {"median_images_per_s": round(statistics.median(v), 2), "runs": v}
        for name, v in rates.items()
    }
    print(f"\n{a.steps} steps of batch {batch}, {os.cpu_count()} cores")
    print("| setting | images/s (median) | runs |\n|---|---|---|")
    for name, row in table.items():
        runs = ", ".join(f"{x:.2f}" for x in row["runs"])
        print(f"| {name} | {row['median_images_per_s']:.2f} | {runs} |")
    if a.out:
        a.out.write_text(json.dumps({"steps": a.steps, "settings": table}, indent=1))


if __name__ == "__main__":
    main()
