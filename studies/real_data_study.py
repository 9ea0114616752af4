"""The paper's claim on a team's own images: does a pretrained base need fewer of them?

For each training-set size K (a seeded sample of K images of the dataset's train split,
each smaller sample inside the larger ones) every arm gets the same budget of images seen:

- one arm per ``--base NAME=MODEL`` (an export): the fine-tuning recipe (``--recipe``,
  ``training/finetune.yaml`` for the shipped SSDlite, ``training/finetune-dfl.yaml`` for
  the distribution-edge design, ``training/finetune-fcos.yaml`` for FCOS from
  ``export/fcos-rcll.onnx``) from that model: its features and box regression kept, a new
  class head;
- ``random``: the same recipe from random weights (``weights: none``) at the from-scratch
  rate of ``training/fast.yaml``.

``--test-days D ...`` makes the second split, transfer rather than memory: every image of
the dataset's folders whose first part (the day, ``20220716/r4``) is one of D is a test
image, every other image a training image (val unused), so no test frame shares a day
with a training frame.

Every run has the same schedule: the K images are listed cyclically ``--epoch-images``
times per epoch, so each run takes ``--epochs`` epochs of the same number of steps,
whatever K is. Each run's last weights are scored on the test split (held-out folders after
``detservo data split --by-folder``), darknet style, per class at IoU 0.5 and 0.75; the
val split is not used.
Results: ``OUT/results.json`` and the table ``OUT/results.md``; runs already in
results.json are kept, so the study can be stopped and run again.

    detservo data import ROBOCUP_MSL --format darknet --out datasets/msl
    detservo data split datasets/msl --by-folder
    python studies/real_data_study.py --data datasets/msl --out runs/real-data \\
        --sizes 25 50 100 200 all --epochs 5
    python studies/real_data_study.py --data datasets/msl --out runs/real-data-dfl \\
        --recipe training/finetune-dfl.yaml \\
        --base general=export/candidates/dfl-general.onnx \\
        --base rcll=export/candidates/dfl-rcll-step10.onnx --sizes all
    python studies/real_data_study.py ... --test-days 20190606 20230709 --sizes 200
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

import numpy as np
import torch

from detservo.config import to_dict
from detservo.datasets import Dataset, load
from detservo.evaluation.metrics import evaluate
from detservo.export.torch_model import load_torch_model
from detservo.training.loop import train
from detservo.training.recipe import load_recipe
from detservo.training.split_predictions import predict_split

ROOT = Path(__file__).resolve().parents[1]
FINETUNE = ROOT / "training" / "finetune.yaml"
SCRATCH = ROOT / "training" / "fast.yaml"


def subset(src: Path, dst: Path, k: int, epoch_images: int, seed: int) -> None:
    """Write ``dst``: ``src`` with ``k`` of its training images (a seeded draw whose first
    ``k`` are the sample for every smaller size) listed cyclically ``epoch_images`` times
    in all, so that an epoch has the same length for every ``k``; test kept, val left out
    (the runs are scored on test after their last epoch, so nothing validates on the way)."""
    coco = json.loads((src / "annotations" / "train.json").read_text())
    if not 0 < k <= epoch_images:
        raise SystemExit(f"--epoch-images {epoch_images} must be >= every size (got {k})")
    order = np.random.default_rng(seed).permutation(len(coco["images"]))
    keep = [coco["images"][i] for i in sorted(order[:k])]
    by_image: dict[int, list[dict]] = {}
    for a in coco["annotations"]:
        by_image.setdefault(a["image_id"], []).append(a)
    images, annotations = [], []
    for i in range(epoch_images):
        img = keep[i % k]
        images.append({**img, "id": i + 1})
        for a in by_image.get(img["id"], []):
            annotations.append({**a, "id": len(annotations) + 1, "image_id": i + 1})
    if dst.exists():
        shutil.rmtree(dst)
    (dst / "annotations").mkdir(parents=True)
    (dst / "images").symlink_to((src / "images").resolve())
    shutil.copy(src / "dataset.yaml", dst / "dataset.yaml")
    shutil.copy(src / "annotations" / "test.json", dst / "annotations" / "test.json")
    (dst / "annotations" / "train.json").write_text(
        json.dumps({**coco, "images": images, "annotations": annotations})
    )


def days_split(src: Path, dst: Path, test_days: list[str]) -> tuple[int, int]:
    """Write ``dst``: every image of ``src`` (all splits pooled) whose folder's first part
    is in ``test_days`` in test, every other image in train. Returns (train, test) counts."""
    pooled_images, pooled_anns, categories = [], [], None
    for path in sorted((src / "annotations").glob("*.json")):
        coco = json.loads(path.read_text())
        categories = coco["categories"]
        offset = len(pooled_images)
        ids = {}
        for img in coco["images"]:
            ids[img["id"]] = offset + len(ids) + 1
            pooled_images.append({**img, "id": ids[img["id"]]})
        pooled_anns += [{**a, "image_id": ids[a["image_id"]]} for a in coco["annotations"]]
    days = {Path(img["file_name"]).parts[0] for img in pooled_images}
    unknown = sorted(set(test_days) - days)
    if unknown:
        raise SystemExit(f"--test-days {unknown}: no such folder in {src} ({sorted(days)})")
    is_test = {img["id"]: Path(img["file_name"]).parts[0] in test_days for img in pooled_images}
    if dst.exists():
        shutil.rmtree(dst)
    (dst / "annotations").mkdir(parents=True)
    (dst / "images").symlink_to((src / "images").resolve())
    shutil.copy(src / "dataset.yaml", dst / "dataset.yaml")
    counts = []
    for name, want in (("train", False), ("test", True)):
        images = [img for img in pooled_images if is_test[img["id"]] == want]
        anns = [a for a in pooled_anns if is_test[a["image_id"]] == want]
        for k, a in enumerate(anns, start=1):
            a["id"] = k
        coco = {"images": images, "annotations": anns, "categories": categories}
        (dst / "annotations" / f"{name}.json").write_text(json.dumps(coco))
        counts.append(len(images))
    return counts[0], counts[1]


def score(checkpoint: Path, ds: Dataset) -> dict:
    """Darknet-style mAP and per-class AP at IoU 0.5 and 0.75 on ``ds``'s test split."""
    model, _ = load_torch_model(checkpoint, score_threshold=0.001, max_detections=100)
    preds = predict_split(model, ds["test"], torch.device("cpu"))
    m = evaluate(ds["test"], preds, ds.class_names)["darknet"]
    return {
        "map50": m["0.5"]["map"],
        "map75": m["0.75"]["map"],
        "ap50": m["0.5"]["ap"],
        "ap75": m["0.75"]["ap"],
    }


def arm_recipe(recipe_path: Path, base: Path | None, epochs: int):
    """The fine-tuning recipe with the base's weights, or (``base`` None) from random
    weights at the from-scratch rate; ``epochs`` epochs, no early stop."""
    recipe = load_recipe(recipe_path)
    common = dict(epochs=epochs, patience=100_000)
    if base is not None:
        return recipe.replace(weights=str(base), **common)
    scratch = load_recipe(SCRATCH)
    return recipe.replace(
        weights="none",
        optimizer=scratch.optimizer,
        schedule=recipe.schedule,
        **common,
    )


def table(results: dict, names: list[str]) -> str:
    """Every run in ``results``, by training-set size, arms in the order they first ran."""
    rows = list(results["runs"].values())
    arms = list(dict.fromkeys(row["arm"] for row in rows))
    rows.sort(key=lambda row: (row["images"], arms.index(row["arm"])))
    lines = [
        "| train images | arm | seconds | mAP@0.5 | mAP@0.75 | "
        + " | ".join(f"{n} @0.5 / @0.75" for n in names)
        + " |",
        "|---|---|---:|---:|---:|" + "---:|" * len(names),
    ]
    for row in rows:
        per_class = " | ".join(f"{row['ap50'][n]:.3f} / {row['ap75'][n]:.3f}" for n in names)
        lines.append(
            f"| {row['images']} | {row['arm']} | {row['seconds']:.0f} | {row['map50']:.3f} | "
            f"{row['map75']:.3f} | {per_class} |"
        )
    a = results["args"]
    lines += [
        "",
        f"Each run: {a['epochs']} epochs of {results['epoch_images']} images "
        f"({results['images_seen']} images seen), batch {results['batch_size']}; scored on "
        f"the test split ({results['test_images']} images) with the last weights.",
    ]
    return "\n".join(lines) + "\n"


def arms(base_items: list[str] | None, no_random: bool, no_base: bool) -> dict[str, Path | None]:
    """Arm name -> the export it starts from (None: random weights), in the order they run:
    each ``NAME=MODEL`` (default ``base``: the shipped SSDlite), then ``random``."""
    if no_base and (no_random or base_items):
        raise SystemExit("--no-base runs random weights only: not with --no-random or --base")
    bases: dict[str, Path | None] = {}
    default = [] if no_base else [f"base={ROOT / 'export' / 'ssdlite-rcll.onnx'}"]
    for item in base_items or default:
        name, sep, model = item.partition("=")
        if not sep or not name or name == "random":
            raise SystemExit(f"--base {item!r}: give NAME=MODEL (NAME not 'random')")
        bases[name] = Path(model)
    if not no_random:
        bases["random"] = None
    return bases


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, required=True, help="a dataset split by folder")
    ap.add_argument("--recipe", type=Path, default=FINETUNE, help="the fine-tuning recipe")
    ap.add_argument(
        "--base",
        action="append",
        metavar="NAME=MODEL",
        help="an arm fine-tuned from MODEL (repeatable; default base=export/ssdlite-rcll.onnx)",
    )
    ap.add_argument("--no-random", action="store_true", help="leave out the random-weights arm")
    ap.add_argument(
        "--no-base", action="store_true", help="leave out the base arms: random weights only"
    )
    ap.add_argument("--test-days", nargs="+", help="the transfer split (module docstring)")
    ap.add_argument("--out", type=Path, default=Path("runs/real-data"))
    ap.add_argument("--sizes", nargs="+", default=["25", "50", "100", "200", "all"])
    ap.add_argument("--epochs", type=int, default=5)
    ap.add_argument("--epoch-images", type=int, default=320, help="images listed per epoch")
    ap.add_argument("--seed", type=int, default=0, help="seed of the training-image draw")
    args = ap.parse_args()
    bases = arms(args.base, args.no_random, args.no_base)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.test_days:
        src = args.data
        args.data = args.out / "days-split"
        n_train, n_test = days_split(src, args.data, args.test_days)
        print(f"{args.data}: train {n_train} images, test {n_test} (days {args.test_days})")
    ds = load(args.data)
    n_train = len(ds["train"])
    results_path = args.out / "results.json"
    results = json.loads(results_path.read_text()) if results_path.exists() else {"runs": {}}
    batch = load_recipe(args.recipe).batch_size
    images_seen = args.epoch_images // batch * batch * args.epochs
    results.update(
        args={k: str(v) for k, v in vars(args).items()},
        epoch_images=args.epoch_images,
        images_seen=images_seen,
        batch_size=batch,
        test_images=len(ds["test"]),
    )
    for k_text in args.sizes:
        k = n_train if k_text == "all" else min(int(k_text), n_train)
        data = args.out / f"data-{k_text}"
        subset(args.data, data, k, args.epoch_images, args.seed)
        for arm, base in bases.items():
            key = f"{arm}-{k_text}"
            if key in results["runs"]:
                continue
            run = args.out / key
            if run.exists():
                shutil.rmtree(run)
            recipe = arm_recipe(args.recipe, base, args.epochs)
            t = time.perf_counter()
            train(data, recipe, run)
            seconds = time.perf_counter() - t
            row = {
                "images": k,
                "arm": arm,
                "images_seen": images_seen,
                "seconds": round(seconds, 1),
                "recipe": to_dict(recipe),
                **score(run / "weights" / "last.pt", ds),
            }
            results["runs"][key] = row
            print(json.dumps({x: row[x] for x in ("images", "arm", "seconds", "map50", "map75")}))
            results_path.write_text(json.dumps(results, indent=2))
    md = table(results, ds.class_names)
    (args.out / "results.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()
