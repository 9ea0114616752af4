"""The fine-tuning loop (``detservo train``), after torchvision's detection references.

One epoch: for each batch, loss = sum of the detector's losses, SGD/AdamW step at
the scheduled learning rate; then validation (darknet-style mAP at IoU 0.5 and
0.75 through :mod:`detservo.evaluation`), the epoch's row in ``metrics.csv`` and
``train_log.jsonl``, curves and sample predictions as PNG, and ``weights/last.pt``
(and ``best.pt`` when mAP@0.5 improved), each written atomically. Training stops
after ``patience`` epochs without improvement.
"""

from __future__ import annotations

import csv
import json
import math
import random
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import torch.utils.data
import yaml

from detservo.config import to_dict
from detservo.datasets.canonical import Dataset, load
from detservo.errors import DetservoError
from detservo.evaluation.metrics import evaluate
from detservo.training import distributed
from detservo.training.checkpoint import (
    annotations_hash,
    load_checkpoint,
    model_state,
    save_checkpoint,
)
from detservo.training.data import DetectionDataset, check_split_for_training, collate
from detservo.training.freeze import apply_freeze, train_mode
from detservo.training.plots import plot_curves, plot_samples
from detservo.training.precision import autocast_dtype
from detservo.training.predict import predict_split
from detservo.training.recipe import TrainRecipe
from detservo.training.registry import (
    adapt_state_dict,
    build_model,
    coco_state_dict,
    set_inference_limits,
)
from detservo.training.schedule import learning_rate

METRIC_COLUMNS = (
    "epoch",
    "step",
    "loss",
    "lr",
    "images_per_s",
    "map50",
    "map75",
    "coco_map50",
    "coco_map",
    "epoch_s",
)


@dataclass
class TrainResult:
    run_dir: Path
    best_map50: float
    history: list[dict]
    model: torch.nn.Module


def init_weights(
    model: torch.nn.Module, recipe: TrainRecipe, dataset: Dataset, explicit_train: bool
) -> str:
    """Load ``recipe.weights`` into ``model``; returns a one-line description."""
    if recipe.weights == "none":
        return "random initialisation"
    if recipe.weights == "coco":
        copied, kept = adapt_state_dict(model, coco_state_dict(recipe.model))
        return (
            f"COCO weights ({len(copied)} tensors; class head re-initialised: {len(kept)} tensors)"
        )
    ckpt = load_checkpoint(recipe.weights)
    if ckpt.get("spec"):
        theirs = [c["name"] for c in ckpt["spec"]["classes"]]
        if theirs != dataset.class_names and not explicit_train:
            raise DetservoError(
                f"checkpoint classes {theirs} differ from the dataset's {dataset.class_names}; "
                "pass --train head|head+neck|all to train a new class head",
                where=recipe.weights,
            )
    copied, kept = adapt_state_dict(model, model_state(ckpt))
    return f"{recipe.weights} ({len(copied)} tensors copied, {len(kept)} re-initialised)"


def _rng_state(generator: torch.Generator) -> dict:
    return {
        "torch": torch.get_rng_state(),
        "python": random.getstate(),
        "data": generator.get_state(),
    }


def _set_rng_state(state: dict, generator: torch.Generator) -> None:
    torch.set_rng_state(state["torch"])
    random.setstate(state["python"])
    generator.set_state(state["data"])


def _worker_init(_worker_id: int) -> None:
    info = torch.utils.data.get_worker_info()
    ds = info.dataset
    if hasattr(ds.source, "reseed"):
        ds.source.reseed([ds.seed, info.seed % 2**63])


def train(
    data: str | Path,
    recipe: TrainRecipe,
    out: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    explicit_train: bool = False,
    max_steps_per_epoch: int | None = None,
) -> TrainResult:
    """Train per ``recipe`` on the dataset ``data`` into the run folder ``out``."""
    ctx = distributed.setup()
    try:
        return _train(
            ctx, Path(data), recipe, Path(out), resume, force, explicit_train, max_steps_per_epoch
        )
    finally:
        distributed.teardown(ctx)


def _train(
    ctx,
    data: Path,
    recipe: TrainRecipe,
    out: Path,
    resume,
    force,
    explicit_train,
    max_steps_per_epoch,
) -> TrainResult:
    dataset = load(data)
    train_split = dataset["train"]
    check_split_for_training(train_split, data / "annotations" / "train.json")
    val_split = dataset.get("val")
    ann_hash = annotations_hash(train_split.to_coco())
    last_path = out / "weights" / "last.pt"
    if out.exists() and not resume and (out / "weights").exists():
        raise DetservoError(
            "run folder exists (pass --resume to continue it, or choose another --out)", where=out
        )

    torch.manual_seed(recipe.seed)
    random.seed(recipe.seed)
    np.random.seed(recipe.seed % 2**32)
    model = build_model(recipe.model, len(dataset.class_names), recipe.input_size)
    set_inference_limits(model, recipe.val_score_threshold, recipe.max_detections)
    weights_note = "resumed"
    checkpoint = None
    if resume:
        checkpoint = load_checkpoint(last_path)
        if checkpoint.get("annotations_hash") != ann_hash and not force:
            raise DetservoError(
                "the training annotations differ from the ones this run started with "
                "(annotation hash mismatch); pass --force to resume anyway",
                where=last_path,
            )
        recipe = _recipe_from(checkpoint["recipe"])
        model.load_state_dict(checkpoint["model"])
    else:
        weights_note = init_weights(model, recipe, dataset, explicit_train)
    frozen = apply_freeze(model, recipe.train)
    device = ctx.device
    if recipe.channels_last:
        model = model.to(memory_format=torch.channels_last)
    model.to(device)
    net = model
    if ctx.distributed:
        net = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None
        )
    params = [p for p in model.parameters() if p.requires_grad]
    opt = recipe.optimizer
    if opt.name == "sgd":
        optimizer = torch.optim.SGD(
            params, lr=opt.lr, momentum=opt.momentum, weight_decay=opt.weight_decay
        )
    else:
        optimizer = torch.optim.AdamW(params, lr=opt.lr, weight_decay=opt.weight_decay)
    amp_dtype = autocast_dtype(recipe.precision, device)
    scaler = torch.amp.GradScaler("cuda") if amp_dtype == torch.float16 else None

    train_data = DetectionDataset(train_split, recipe.augment, seed=recipe.seed)
    generator = torch.Generator().manual_seed(recipe.seed)
    sampler = None
    if ctx.distributed:
        sampler = torch.utils.data.DistributedSampler(
            train_data, ctx.world_size, ctx.rank, shuffle=True, seed=recipe.seed
        )
    loader = torch.utils.data.DataLoader(
        train_data,
        batch_size=recipe.batch_size,
        shuffle=sampler is None,
        sampler=sampler,
        num_workers=recipe.workers,
        collate_fn=collate,
        generator=generator,
        worker_init_fn=_worker_init if recipe.workers > 0 else None,
        persistent_workers=False,
        drop_last=len(train_data) > recipe.batch_size * ctx.world_size,
    )
    steps_per_epoch = (
        len(loader) if max_steps_per_epoch is None else min(len(loader), max_steps_per_epoch)
    )
    total_steps = steps_per_epoch * recipe.epochs

    start_epoch, step, best, stale, history = 0, 0, -math.inf, 0, []
    if checkpoint is not None:
        optimizer.load_state_dict(checkpoint["optimizer"])
        start_epoch, step, stale = checkpoint["epoch"], checkpoint["step"], checkpoint["stale"]
        best, history = checkpoint["best_map"], checkpoint["history"]
        _set_rng_state(checkpoint["rng"], generator)

    if ctx.is_main:
        (out / "weights").mkdir(parents=True, exist_ok=True)
        (out / "config.yaml").write_text(
            yaml.safe_dump(
                {
                    "data": str(data),
                    "world_size": ctx.world_size,
                    "weights_note": weights_note,
                    **to_dict(recipe),
                },
                sort_keys=False,
            ),
            encoding="utf-8",
        )
    log = _Log(out, ctx.is_main)
    log.event(
        {
            "event": "start",
            "resume": resume,
            "weights": weights_note,
            "recipe": to_dict(recipe),
            "device": str(device),
            "precision": str(amp_dtype),
            "world_size": ctx.world_size,
            "train_images": len(train_split),
        }
    )
    names = dataset.class_names

    from rich.progress import TextColumn

    from detservo.progress import make_progress

    for epoch in range(start_epoch, recipe.epochs):
        if stale >= recipe.patience:
            log.event({"event": "early_stop", "epoch": epoch, "best_map50": best})
            break
        if sampler is not None:
            sampler.set_epoch(epoch)
        train_mode(net, frozen)
        t0 = time.perf_counter()
        seen, loss_sum, n_steps = 0, 0.0, 0
        progress = make_progress(
            TextColumn(
                "loss {task.fields[loss]:.3f} lr {task.fields[lr]:.2e} {task.fields[ips]:.1f} img/s"
            )
        )
        progress.disable = not ctx.is_main
        with progress:
            task = progress.add_task(
                f"epoch {epoch + 1}/{recipe.epochs}",
                total=steps_per_epoch,
                loss=0.0,
                lr=0.0,
                ips=0.0,
            )
            for images, targets, _ in loader:
                if n_steps >= steps_per_epoch:
                    break
                lr = learning_rate(step, total_steps, steps_per_epoch, opt.lr, recipe.schedule)
                for group in optimizer.param_groups:
                    group["lr"] = lr
                images = [im.to(device) for im in images]
                targets = [{k: v.to(device) for k, v in t.items()} for t in targets]
                try:
                    with torch.autocast(
                        device.type, dtype=amp_dtype, enabled=amp_dtype is not None
                    ):
                        losses = net(images, targets)
                    loss = sum(losses.values())
                except torch.OutOfMemoryError:
                    raise DetservoError(
                        f"out of memory at batch size {recipe.batch_size}; try --batch-size {max(1, recipe.batch_size // 2)}"
                    ) from None
                if not math.isfinite(loss.item()):
                    raise DetservoError(
                        f"training diverged: loss is {loss.item()} at step {step} (lower optimizer.lr?)"
                    )
                optimizer.zero_grad(set_to_none=True)
                if scaler is not None:
                    scaler.scale(loss).backward()
                    scaler.step(optimizer)
                    scaler.update()
                else:
                    loss.backward()
                    optimizer.step()
                step += 1
                n_steps += 1
                seen += len(images)
                loss_sum += loss.item()
                ips = seen * ctx.world_size / (time.perf_counter() - t0)
                progress.update(task, advance=1, loss=loss_sum / n_steps, lr=lr, ips=ips)
        epoch_s = time.perf_counter() - t0
        distributed.sync_buffers(ctx, model)
        mean_loss, ips = distributed.mean_over_ranks(
            ctx, [loss_sum / max(n_steps, 1), seen / epoch_s]
        )
        row = {
            "epoch": epoch + 1,
            "step": step,
            "loss": mean_loss,
            "lr": lr,
            "images_per_s": ips * ctx.world_size,
            "epoch_s": epoch_s,
        }
        predictions = []
        validate = (epoch + 1) % recipe.val_every == 0 or epoch + 1 == recipe.epochs
        if ctx.is_main and validate and val_split is not None and len(val_split):
            predictions = predict_split(
                model, val_split, device, batch_size=recipe.batch_size, autocast_dtype=amp_dtype
            )
            metrics = evaluate(val_split, predictions, names)
            row.update(
                map50=metrics["darknet"]["0.5"]["map"],
                map75=metrics["darknet"]["0.75"]["map"],
                coco_map50=metrics["coco"]["0.5"]["map"],
                coco_map=metrics["coco"]["0.5:0.95"]["map"],
            )
        improved = False
        if validate:
            score = row.get("map50", -mean_loss)
            improved = score > best
            best, stale = (score, 0) if improved else (best, stale + 1)
        history.append(row)
        if ctx.is_main:
            state = {
                "model": model.state_dict(),
                "model_name": recipe.model,
                "num_classes": len(names),
                "input_size": recipe.input_size,
                "optimizer": optimizer.state_dict(),
                "epoch": epoch + 1,
                "step": step,
                "best_map": best,
                "stale": stale,
                "history": history,
                "rng": _rng_state(generator),
                "recipe": to_dict(recipe),
                "spec": dataset.spec.to_dict(),
                "annotations_hash": ann_hash,
            }
            save_checkpoint(last_path, state)
            if improved:
                save_checkpoint(out / "weights" / "best.pt", state)
            log.epoch(row)
            plot_curves(history, out / "curves.png")
            if predictions and val_split is not None:
                plot_samples(
                    val_split, predictions, names, out / "samples.png", n=recipe.sample_images
                )
        distributed.barrier(ctx)
    log.event({"event": "end", "best": best, "epochs": len(history)})
    return TrainResult(out, best, history, model)


def _recipe_from(saved: dict) -> TrainRecipe:
    from detservo.config import from_dict

    return from_dict(TrainRecipe, saved, where="checkpoint recipe")


class _Log:
    """metrics.csv (a row per epoch) and train_log.jsonl (every event), rank 0 only."""

    def __init__(self, out: Path, enabled: bool):
        self.out, self.enabled = out, enabled

    def event(self, record: dict) -> None:
        if self.enabled:
            with open(self.out / "train_log.jsonl", "a", encoding="utf-8") as f:
                f.write(json.dumps({"time": time.time(), **record}, default=str) + "\n")

    def epoch(self, row: dict) -> None:
        if not self.enabled:
            return
        self.event({"event": "epoch", **row})
        path = self.out / "metrics.csv"
        new = not path.exists()
        with open(path, "a", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, fieldnames=METRIC_COLUMNS)
            if new:
                writer.writeheader()
            writer.writerow({k: row.get(k, "") for k in METRIC_COLUMNS})
