"""The paper's claim, tested: fine-tuning a pretrained detector's head needs far less
data than training from scratch.

Without a reachable model hub the "off-the-shelf" model is this project's own:
SSDlite-320 trained from random weights on a large synthetic RCLL set (``--base``: a
fast-tier checkpoint, such as ``runs/fast/weights/best.pt`` from training/fast.yaml on
the 4000 training images of datasets/rcll-synth; without ``--base`` the script renders
and trains a smaller one). The small datasets come from a shifted domain
(studies/configs/shifted-domain.yaml: another camera, darker warmer light, more colour
variation and noise). For each size K of the small training set, three arms get the same
budget of images seen:

- ``head``: the base model, detection head fine-tuned (``--train head``);
- ``all``: the base model, every layer fine-tuned (``--train all``);
- ``scratch``: random weights, every layer trained.

Each arm is scored on the shifted domain's test split (darknet-style mAP at
IoU 0.5 and 0.75). Results: ``OUT/results.json`` and ``OUT/results.md``.

    python studies/pretrain_finetune.py --out runs/pretrain-finetune \
        --base runs/fast/weights/best.pt --shift-images 1000 --sizes 50 200 \
        --budget 1200 --arms head all scratch
    # a fine-tuning rate a tenth of the from-scratch one:
    python studies/pretrain_finetune.py --out runs/pretrain-finetune-2 \
        --base BASE.pt --shift-images 1000 --sizes 50 200 --budget 1200 \
        --arms head all --lr 0.0003
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import time
from pathlib import Path

import torch

from detservo.config import from_dict, to_dict
from detservo.datasets import load
from detservo.datasets.synth import synthesize
from detservo.evaluation.metrics import evaluate
from detservo.export.torch_model import load_torch_model
from detservo.training.loop import train
from detservo.training.recipe import TrainRecipe, load_recipe
from detservo.training.split_predictions import predict_split

HERE = Path(__file__).resolve().parent
RECIPE = HERE.parent / "training" / "fast.yaml"


def subset(src: Path, dst: Path, k: int) -> Path:
    """``src`` with only its first ``k`` training images (val and test kept); images linked."""
    if dst.exists():
        shutil.rmtree(dst)
    (dst / "annotations").mkdir(parents=True)
    (dst / "images").symlink_to((src / "images").resolve())
    shutil.copy(src / "dataset.yaml", dst / "dataset.yaml")
    for name in ("val", "test"):
        shutil.copy(src / "annotations" / f"{name}.json", dst / "annotations" / f"{name}.json")
    coco = json.loads((src / "annotations" / "train.json").read_text())
    keep = coco["images"][:k]
    ids = {r["id"] for r in keep}
    coco["images"] = keep
    coco["annotations"] = [a for a in coco["annotations"] if a["image_id"] in ids]
    (dst / "annotations" / "train.json").write_text(json.dumps(coco))
    return dst


def score(checkpoint: Path, data: Path) -> dict:
    model, _ = load_torch_model(checkpoint, score_threshold=0.001, max_detections=100)
    ds = load(data)
    preds = predict_split(model, ds["test"], torch.device("cpu"))
    m = evaluate(ds["test"], preds, ds.class_names)
    return {
        "map50": m["darknet"]["0.5"]["map"],
        "map75": m["darknet"]["0.75"]["map"],
        "ap50": m["darknet"]["0.5"]["ap"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path("runs/pretrain-finetune"))
    ap.add_argument("--base", type=Path, default=None, help="base checkpoint (else trained here)")
    ap.add_argument("--arms", nargs="+", default=["head", "all", "scratch"])
    ap.add_argument("--base-images", type=int, default=2000)
    ap.add_argument("--base-epochs", type=int, default=6)
    ap.add_argument("--shift-images", type=int, default=700)
    ap.add_argument("--sizes", type=int, nargs="+", default=[25, 50, 100, 200])
    ap.add_argument(
        "--budget", type=int, default=960, help="training images seen per small-data run"
    )
    ap.add_argument("--batch-size", type=int, default=8)
    ap.add_argument(
        "--lr",
        type=float,
        default=None,
        help="AdamW rate of the small-data runs (default: the fast tier's, 0.003)",
    )
    args = ap.parse_args()
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    base_data, shift_data = out / "data-base", out / "data-shift"
    if args.base is None and not base_data.exists():
        synthesize(base_data, args.base_images, seed=101)
    if not shift_data.exists():
        synthesize(
            shift_data, args.shift_images, seed=202, config=HERE / "configs" / "shifted-domain.yaml"
        )
    recipe = from_dict(
        TrainRecipe,
        {
            **to_dict(load_recipe(RECIPE)),
            "weights": "none",
            "epochs": args.base_epochs,
            "batch_size": 16,
            "schedule": {"kind": "cosine", "warmup_iters": 50},
            "val_every": 2,
        },
    )
    if args.base is None:
        base_ckpt = out / "base" / "weights" / "best.pt"
        if not base_ckpt.exists():
            train(base_data, recipe, out / "base")
    else:
        base_ckpt = args.base
    results_path = out / "results.json"
    previous = json.loads(results_path.read_text()) if results_path.exists() else {"runs": []}
    results = {
        "base": {"checkpoint": str(base_ckpt), "on_shift_test": score(base_ckpt, shift_data)}
        if Path(base_ckpt).exists()
        else previous.get("base"),
        # rows of arms not run this time are kept (the arms can run in separate calls)
        "runs": [r for r in previous["runs"] if r["arm"] not in args.arms],
        "args": {k: str(v) for k, v in vars(args).items()},
    }
    for k in args.sizes:
        data = subset(shift_data, out / f"data-shift-{k}", k)
        steps_per_epoch = max(1, k // args.batch_size)
        epochs = math.ceil(args.budget / (steps_per_epoch * args.batch_size))
        arms = {
            "head": (str(base_ckpt), "head"),
            "all": (str(base_ckpt), "all"),
            "scratch": ("none", "all"),
        }
        for arm in args.arms:
            weights, mode = arms[arm]
            run = out / f"{arm}-{k}"
            if run.exists():
                shutil.rmtree(run)
            r = from_dict(
                TrainRecipe,
                {
                    **to_dict(recipe),
                    "weights": weights,
                    "train": mode,
                    "epochs": epochs,
                    "batch_size": args.batch_size,
                    "schedule": {"kind": "cosine", "warmup_iters": 10},
                    "optimizer": {
                        **to_dict(recipe.optimizer),
                        "lr": args.lr or recipe.optimizer.lr,
                    },
                    "patience": 10**6,
                    "val_every": epochs,
                },
            )
            t = time.perf_counter()
            train(data, r, run, explicit_train=True)
            row = {
                "images": k,
                "arm": arm,
                "epochs": epochs,
                "seconds": round(time.perf_counter() - t, 1),
                **score(run / "weights" / "last.pt", data),
            }
            results["runs"].append(row)
            print(json.dumps(row), flush=True)
            (out / "results.json").write_text(json.dumps(results, indent=2))
    lines = [
        "| train images (shifted) | head fine-tune mAP@0.5 / @0.75 | all fine-tune | from scratch |",
        "|---|---|---|---|",
    ]
    for k in args.sizes:
        cells = []
        for arm in ("head", "all", "scratch"):
            row = next((r for r in results["runs"] if r["images"] == k and r["arm"] == arm), None)
            cells.append("not run" if row is None else f"{row['map50']:.3f} / {row['map75']:.3f}")
        lines.append(f"| {k} | " + " | ".join(cells) + " |")
    b = results["base"]
    lines.append("")
    if b:
        lines.append(
            f"Base model {b['checkpoint']}: mAP@0.5 {b['on_shift_test']['map50']:.3f} / "
            f"@0.75 {b['on_shift_test']['map75']:.3f} on the shifted test split, no fine-tuning."
        )
    lines.append(f"Total wall time {time.perf_counter() - t0:.0f} s.")
    (out / "results.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
