"""The fine-tuning loop (``detservo train``), after torchvision's detection references.

One epoch: for each batch, loss = sum of the detector's losses, SGD/AdamW step at
the scheduled learning rate; then validation (darknet-style mAP at IoU 0.5 and
0.75 through :mod:`detservo.evaluation`), the epoch's row in ``metrics.csv`` and
``train_log.jsonl``, curves and sample predictions as PNG, and ``weights/last.pt``
(and ``best.pt`` when mAP@0.5 improved), each written atomically. Training stops
after ``patience`` validations without improvement. Without a val split nothing is
validated and ``best.pt`` is the epoch of the lowest mean training loss.

The run folder: a new run needs a new or empty folder, or one an earlier run left
before its first checkpoint (no ``weights/*.pt``: it is started over); a folder that
holds a checkpoint is continued only with ``resume``, under the recipe saved in
``last.pt`` (:func:`resumed_recipe` says what may change).
"""

from __future__ import annotations

import csv
import json
import math
import random
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.utils.data
import yaml

from detservo.config import to_dict
from detservo.datasets.canonical import Dataset, load
from detservo.errors import ConfigError, DetservoError
from detservo.evaluation.metrics import darknet_block, evaluate, group_by_class
from detservo.training import distributed
from detservo.training.backbone_transfer import has_fpn_body, ssdlite_backbone_as_fpn_body
from detservo.training.batchnorm import recalibrate_batchnorm
from detservo.training.checkpoint import (
    FORMAT,
    annotations_hash,
    load_checkpoint,
    model_state,
    save_checkpoint,
)
from detservo.training.data import DetectionDataset, check_split_for_training, collate
from detservo.training.ema import WeightAverage
from detservo.training.freeze import apply_freeze, batchnorm_layers, train_mode
from detservo.training.plots import plot_curves, plot_samples
from detservo.training.precision import autocast_dtype
from detservo.training.recipe import TrainRecipe
from detservo.training.registry import (
    adapt_state_dict,
    build_model,
    coco_state_dict,
    set_inference_limits,
    set_roi_samples,
)
from detservo.training.schedule import learning_rate
from detservo.training.split_predictions import predict_split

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
    "raw_map50",
    "raw_map75",
    "epoch_s",
)
"""``raw_map50`` / ``raw_map75``: with ``ema``, the val mAP of the trained weights themselves,
beside the average's in ``map50`` / ``map75``."""


@dataclass
class TrainResult:
    """``best_map50`` is the best val mAP@0.5, None when nothing was validated (no val
    split); ``best_epoch`` the epoch saved as best.pt (None when no epoch was trained)."""

    run_dir: Path
    best_map50: float | None
    history: list[dict]
    model: torch.nn.Module
    best_epoch: int | None = None
    validated: bool = True

    @property
    def last_epoch(self) -> int:
        return self.history[-1]["epoch"] if self.history else 0

    def summary(self) -> str:
        """One line: the best val mAP, or that nothing was validated, and the checkpoints."""
        folder = f"run folder {self.run_dir}"
        if self.best_epoch is None:
            return f"no epoch trained; {folder}"
        if not self.validated:
            loss = next(r["loss"] for r in self.history if r["epoch"] == self.best_epoch)
            return (
                "no validation (the dataset has no val split): weights/best.pt is epoch "
                f"{self.best_epoch} (lowest training loss {loss:.4f}), weights/last.pt epoch "
                f"{self.last_epoch}; {folder}"
            )
        return (
            f"best val mAP@0.5 {self.best_map50:.4f} (epoch {self.best_epoch}, weights/best.pt); "
            f"{folder}"
        )


RESUME_MAY_CHANGE = ("epochs", "workers", "precision")
"""Recipe values a resumed run may change: how far it trains, and how the same
computation is run (data loader processes, numeric precision)."""

RESUME_REASONS = {
    "model": "the checkpoint holds that model's weights",
    "weights": "a resumed run starts from its own last.pt, not from other weights",
    "train": "the frozen layers and the optimiser's parameters were set up for it",
    "batch_size": "the optimiser state, the data order and the step count were made at it",
    "input_size": "the model was built and trained at it",
    "input_width": "the model was built and trained at it",
    "anchor_scales": "the box head was trained against those anchors",
    "optimizer": "the optimiser state was made with it",
    "schedule": "the learning rates so far followed it",
}

RUN_FILES = {"config.yaml", "train_log.jsonl", "metrics.csv", "curves.png", "samples.png"}
"""What a run writes besides ``weights/``."""


def resumed_recipe(
    saved: TrainRecipe,
    given: TrainRecipe | None,
    overrides: Mapping[str, Any],
    where,
    epochs_done: int,
) -> TrainRecipe:
    """The recipe a resumed run continues under: the ``saved`` one, with the values in
    :data:`RESUME_MAY_CHANGE` taken from ``overrides`` (command-line values) or ``given``
    (a recipe passed again). Any other difference is refused, with the reason.

    More or fewer epochs are safe because the learning rate is a pure function of the
    optimiser step and the planned total (:mod:`detservo.training.schedule`): from the
    resumed step on, the run follows the schedule of a run planned for the new number of
    epochs (a step schedule's milestones are epochs and do not move; a cosine is
    re-spread over the new total, so its rate at the resumed step changes once).
    """
    saved_values = to_dict(saved)
    changes: dict[str, Any] = {}
    sources = []
    if given is not None:
        sources.append(("the recipe", to_dict(given)))
    sources.append(("the command line", {k: v for k, v in overrides.items() if v is not None}))
    for source, values in sources:
        for key, value in values.items():
            if value == saved_values[key]:
                continue
            if key in RESUME_MAY_CHANGE:
                changes[key] = value
                continue
            flag = f"--{key.replace('_', '-')} {value}" if source == "the command line" else None
            asked = flag or f"{key} {value!r} in {source}"
            reason = RESUME_REASONS.get(key, "the run so far was trained with it")
            raise DetservoError(
                f"--resume continues the run under its saved recipe: {asked} differs from the "
                f"run's {saved_values[key]!r} ({reason}); start a new run in another --out "
                "to change it",
                where=where,
            )
    epochs = changes.get("epochs")
    if epochs is not None and epochs < epochs_done:
        raise DetservoError(
            f"--epochs {epochs}: the run has already trained {epochs_done} epochs "
            f"(ask for {epochs_done} or more)",
            where=where,
        )
    try:
        return saved.replace(**changes)
    except ConfigError as exc:
        raise DetservoError(exc.problem, where=where) from None


CALIBRATION_IMAGES = 32
"""Training images on which an ONNX model's BatchNorm statistics are re-estimated."""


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
    if str(recipe.weights).lower().endswith(".onnx"):
        return _init_from_onnx(model, recipe, dataset, explicit_train)
    ckpt = load_checkpoint(recipe.weights)
    new_head = bool(ckpt.get("spec")) and _check_classes(
        [c["name"] for c in ckpt["spec"]["classes"]],
        dataset,
        recipe,
        explicit_train,
        recipe.weights,
    )
    if ckpt.get("format") == FORMAT and ckpt.get("model_name") == recipe.model:
        _check_anchors((ckpt.get("recipe") or {}).get("anchor_scales"), recipe, recipe.weights)
    copied, kept = _fit_state(model, model_state(ckpt), new_head)
    return f"{recipe.weights} ({len(copied)} tensors copied, {len(kept)} re-initialised)"


def _fit_state(
    model: torch.nn.Module, state: dict[str, torch.Tensor], new_class_head: bool = False
) -> tuple[list[str], list[str]]:
    """``adapt_state_dict``, with an SSDlite backbone renamed first when ``model`` is an
    R-CNN with an FPN body (:mod:`detservo.training.backbone_transfer`), and without the
    class head when ``new_class_head`` (:func:`without_class_head`)."""
    if new_class_head:
        state = without_class_head(state)
    if has_fpn_body(model):
        state = ssdlite_backbone_as_fpn_body(state, model) or state
    return adapt_state_dict(model, state)


def _check_classes(
    theirs: list[str],
    dataset: Dataset,
    recipe: TrainRecipe,
    explicit_train: bool,
    where,
    source: str = "checkpoint",
) -> bool:
    """Whether the weights' classes ``theirs`` differ from the dataset's, so that a new
    class head is trained (:func:`without_class_head`); raises unless the recipe
    (``other_classes: new_head``) or an explicit ``--train`` asks for one."""
    if theirs == dataset.class_names:
        return False
    if recipe.other_classes != "new_head" and not explicit_train:
        raise DetservoError(
            f"{source} classes {theirs} differ from the dataset's {dataset.class_names}; "
            "pass --train head|head+neck|all (or set other_classes: new_head in the recipe) "
            "to train a new class head",
            where=where,
        )
    return True


CLASS_HEAD_KEYS = ("classification_head", "roi_heads.box_predictor.cls_score")
"""Parameter-name parts of the class head (SSD, RetinaNet, FCOS: every layer of the
classification head; Faster R-CNN: the class scoring layer)."""


def without_class_head(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """``state`` less its class head: weights trained on other classes give the features
    and the box regression, never the scores of classes that happen to share an index."""
    return {k: v for k, v in state.items() if not any(part in k for part in CLASS_HEAD_KEYS)}


def _check_anchors(theirs: list[float] | None, recipe: TrainRecipe, where) -> None:
    ours = list(recipe.anchor_scales) if recipe.anchor_scales is not None else None
    if theirs != ours:
        raise DetservoError(
            f"checkpoint was trained with anchor_scales {theirs}, the recipe has "
            f"{ours}: its box head would decode against other anchors",
            where=where,
        )


def _init_from_onnx(
    model: torch.nn.Module, recipe: TrainRecipe, dataset: Dataset, explicit_train: bool
) -> str:
    """Weights from an exported model and its card (:mod:`detservo.training.onnx_weights`),
    BatchNorm re-estimated on training images."""
    from detservo.export.card import card_path, read_card
    from detservo.training.onnx_weights import check_trainable, unfold_onnx

    where = recipe.weights
    if not Path(where).is_file():
        raise DetservoError("ONNX model not found", where=where)
    card = read_card(card_path(where))
    check_trainable(card, where)  # before any model is built
    source_name = str(card.get("model_name"))
    backbone_only = source_name != recipe.model
    if backbone_only and not (source_name.startswith("ssdlite") and has_fpn_body(model)):
        raise DetservoError(
            f"the model is a {source_name}, the recipe trains a {recipe.model} "
            "(an SSDlite export gives its backbone only to an R-CNN with an FPN body)",
            where=where,
        )
    new_head = _check_classes(
        [c["name"] for c in card["classes"]], dataset, recipe, explicit_train, where, "model"
    )
    made_with = (card.get("provenance") or {}).get("recipe")
    if made_with is not None and not backbone_only:
        _check_anchors(made_with.get("anchor_scales"), recipe, where)
    # the source's own anchors: the unfolded graph is checked against the file's boxes
    anchor_scales = (
        (made_with or {}).get("anchor_scales") if backbone_only else recipe.anchor_scales
    )
    width, height = int(card["input"]["width"]), int(card["input"]["height"])
    source = build_model(  # a torchvision-full graph's input is the resize of its shorter side
        source_name,
        len(card["classes"]),
        height,
        tuple(anchor_scales) if anchor_scales else None,
        input_width=width if width != height and card["graph"] == "ssd-raw" else None,
    )
    split = dataset["train"]
    picks = np.unique(np.linspace(0, len(split) - 1, min(CALIBRATION_IMAGES, len(split))).round())
    report = unfold_onnx(source, where, [split.read_image(int(i)) for i in picks])
    copied, kept = _fit_state(model, source.state_dict(), new_head)
    what = f"{source_name} backbone" if backbone_only else "tensors"
    return f"{where} ({report.describe()}; {len(copied)} {what} copied, {len(kept)} re-initialised)"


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
    recipe: TrainRecipe | None,
    out: str | Path,
    *,
    resume: bool = False,
    force: bool = False,
    explicit_train: bool = False,
    max_steps_per_epoch: int | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> TrainResult:
    """Train per ``recipe`` (with ``overrides``, e.g. command-line values, applied) on the
    dataset ``data`` into the run folder ``out``.

    With ``resume`` the run in ``out`` continues under the recipe saved in its last.pt;
    ``recipe`` (None: the saved one) and ``overrides`` may change only what
    :func:`resumed_recipe` allows.
    """
    if max_steps_per_epoch is not None and max_steps_per_epoch < 1:
        raise DetservoError(f"max steps per epoch must be >= 1, got {max_steps_per_epoch}")
    if recipe is None and not resume:
        raise DetservoError("a recipe is needed to start a run")
    ctx = distributed.setup()
    try:
        trainer = Trainer(
            ctx, Path(data), recipe, Path(out), resume, force, explicit_train, overrides or {}
        )
        return trainer.run(max_steps_per_epoch)
    finally:
        distributed.teardown(ctx)


class Trainer:
    """One run: set up model, optimiser and data (or restore them from ``last.pt``), then
    alternate :meth:`train_epoch`, :meth:`validate` and :meth:`save`."""

    def __init__(
        self,
        ctx,
        data: Path,
        recipe: TrainRecipe | None,
        out: Path,
        resume: bool,
        force: bool,
        explicit_train: bool,
        overrides: Mapping[str, Any],
    ):
        self.ctx, self.data, self.out = ctx, data, out
        self.dataset = load(data)
        self.names = self.dataset.class_names
        self.train_split = self.dataset["train"]
        check_split_for_training(self.train_split, data / "annotations" / "train.json")
        self.val_split = self.dataset.get("val")
        self.ann_hash = annotations_hash(self.train_split.to_coco())
        self.last_path = out / "weights" / "last.pt"
        checkpoint = self._checkpoint_to_resume(force) if resume else None
        if checkpoint:
            saved = _recipe_from(checkpoint["recipe"])
            recipe = resumed_recipe(saved, recipe, overrides, out, checkpoint["epoch"])
            self.resume_note = _schedule_note(
                saved, recipe, checkpoint["step"], checkpoint["epoch"]
            )
        else:
            recipe = recipe.replace(**overrides)
            self.resume_note = None
            self._claim_run_folder()
        self.recipe = recipe
        torch.manual_seed(recipe.seed)
        random.seed(recipe.seed)
        np.random.seed(recipe.seed % 2**32)
        self.model = build_model(
            recipe.model,
            len(self.names),
            recipe.input_size,
            recipe.anchor_scales,
            input_width=recipe.input_width,
            iou_loss=recipe.iou_loss,
        )
        set_inference_limits(
            self.model, recipe.val_score_threshold, recipe.max_detections, recipe.proposals
        )
        if recipe.roi_samples is not None:
            set_roi_samples(self.model, recipe.roi_samples)
        if checkpoint:
            self.model.load_state_dict(checkpoint.get("train_model", checkpoint["model"]))
            self.weights_note = f"resumed from {self.last_path}"
        else:
            self.weights_note = init_weights(self.model, recipe, self.dataset, explicit_train)
        self.frozen = apply_freeze(self.model, recipe.train)
        if recipe.batchnorm == "frozen":  # kept in eval mode and not re-estimated, as frozen parts
            self.frozen += batchnorm_layers(self.model)
        if recipe.channels_last:
            self.model = self.model.to(memory_format=torch.channels_last)
        self.model.to(ctx.device)
        self.net = self.model
        if ctx.distributed:
            ids = [ctx.device.index] if ctx.device.type == "cuda" else None
            self.net = torch.nn.parallel.DistributedDataParallel(self.model, device_ids=ids)
        self.optimizer = _make_optimizer(self.model, recipe)
        self.ema = None
        if recipe.ema is not None:
            self.ema = WeightAverage(self.model, recipe.ema.decay, recipe.ema.ramp_steps)
            if checkpoint:
                self.ema.model.load_state_dict(checkpoint["model"])
        self.amp_dtype = autocast_dtype(recipe.precision, ctx.device)
        self.scaler = torch.amp.GradScaler("cuda") if self.amp_dtype == torch.float16 else None
        self.generator = torch.Generator().manual_seed(recipe.seed)
        self.sampler, self.loader = self._make_loader()
        self.epoch, self.step, self.best, self.stale, self.history = 0, 0, -math.inf, 0, []
        self.best_epoch = None
        self.validated = self.val_split is not None and len(self.val_split) > 0
        if checkpoint:
            self.optimizer.load_state_dict(checkpoint["optimizer"])
            self.epoch, self.step, self.stale = (
                checkpoint["epoch"],
                checkpoint["step"],
                checkpoint["stale"],
            )
            self.best, self.history = checkpoint["best_map"], checkpoint["history"]
            self.best_epoch = (
                checkpoint["best_epoch"]
                if "best_epoch" in checkpoint
                else _epoch_scoring(self.history, self.best)
            )
            _set_rng_state(checkpoint["rng"], self.generator)
        self.log = _Log(out, ctx.is_main)

    def _claim_run_folder(self) -> None:
        """Refuse an ``out`` that holds a checkpoint or other files; clear the files of a
        run that stopped before its first checkpoint, so that it starts over."""
        out = self.out
        if not out.exists():
            return
        if not out.is_dir():
            raise DetservoError("run folder is not a folder", where=out)
        weights = out / "weights"
        if weights.is_dir() and any(p.suffix == ".pt" for p in weights.iterdir()):
            raise DetservoError(
                "run folder exists (pass --resume to continue it, or choose another --out)",
                where=out,
            )
        stray = sorted(
            p.name
            for p in out.iterdir()
            if p.name not in RUN_FILES and p.name != "weights" and not p.name.startswith(".")
        )
        if weights.exists() and not weights.is_dir():
            stray.insert(0, "weights")
        elif weights.is_dir():
            stray += [f"weights/{p.name}" for p in weights.iterdir() if not p.name.startswith(".")]
        if stray:
            raise DetservoError(
                f"--out holds files that are not a run's ({stray[0]}); choose a new or empty "
                "folder",
                where=out,
            )
        left = [out / n for n in sorted(RUN_FILES) if (out / n).exists()]
        if left and self.ctx.is_main:
            for path in left:
                path.unlink()
            sys.stderr.write(
                f"note: {out}: an earlier run stopped before its first checkpoint; starting "
                "it over\n"
            )

    def _checkpoint_to_resume(self, force: bool) -> dict:
        if not self.out.is_dir():
            raise DetservoError("no run to resume: the folder does not exist", where=self.out)
        if not self.last_path.is_file():
            raise DetservoError(
                "no checkpoint to resume: the run stopped before its first epoch ended; "
                "run the same command without --resume to start it over",
                where=self.last_path,
            )
        checkpoint = load_checkpoint(self.last_path, resume=True)
        if checkpoint.get("annotations_hash") != self.ann_hash and not force:
            raise DetservoError(
                "the training annotations differ from the ones this run started with "
                "(annotation hash mismatch); pass --force to resume anyway",
                where=self.last_path,
            )
        return checkpoint

    def _make_loader(self):
        recipe, ctx = self.recipe, self.ctx
        train_data = DetectionDataset(self.train_split, recipe.augment, seed=recipe.seed)
        sampler = None
        if ctx.distributed:
            sampler = torch.utils.data.DistributedSampler(
                train_data, ctx.world_size, ctx.rank, shuffle=True, seed=recipe.seed
            )
        loader = self._loader(
            train_data,
            shuffle=sampler is None,
            sampler=sampler,
            generator=self.generator,
            drop_last=len(train_data) > recipe.batch_size * ctx.world_size,
        )
        return sampler, loader

    def _loader(self, dataset, **kwargs) -> torch.utils.data.DataLoader:
        """A DataLoader of ``dataset`` with the recipe's batch size and workers."""
        workers = self.recipe.workers
        return torch.utils.data.DataLoader(
            dataset,
            batch_size=self.recipe.batch_size,
            num_workers=workers,
            collate_fn=collate,
            worker_init_fn=_worker_init if workers > 0 else None,
            **kwargs,
        )

    def run(self, max_steps_per_epoch: int | None = None) -> TrainResult:
        recipe = self.recipe
        steps = (
            len(self.loader)
            if max_steps_per_epoch is None
            else min(len(self.loader), max_steps_per_epoch)
        )
        self._write_config()
        if self.resume_note and self.ctx.is_main:
            self.log.event({"event": "resume", "note": self.resume_note})
            sys.stderr.write(f"note: {self.resume_note}\n")
        self.log.event(
            {
                "event": "start",
                "weights": self.weights_note,
                "recipe": to_dict(recipe),
                "device": str(self.ctx.device),
                "precision": str(self.amp_dtype),
                "world_size": self.ctx.world_size,
                "train_images": len(self.train_split),
            }
        )
        while self.epoch < recipe.epochs:
            if self.stale >= recipe.patience:
                self.log.event(
                    {"event": "early_stop", "epoch": self.epoch, "best_map50": self.best}
                )
                break
            row = self.train_epoch(steps, steps * recipe.epochs)
            self.epoch += 1
            validate = self.epoch % recipe.val_every == 0 or self.epoch == recipe.epochs
            if validate:
                self.recalibrate()
            predictions = self.validate(row) if validate else []
            improved = False
            if validate:
                score = row.get("map50", -row["loss"])
                improved = score > self.best
                self.best, self.stale = (score, 0) if improved else (self.best, self.stale + 1)
                if improved:
                    self.best_epoch = self.epoch
            self.history.append(row)
            self.save(row, improved, predictions)
            distributed.barrier(self.ctx)
        best = self.best if self.validated and self.best_epoch is not None else None
        self.log.event(
            {
                "event": "end",
                "best_map50": best,
                "best_epoch": self.best_epoch,
                "validated": self.validated,
                "epochs": len(self.history),
            }
        )
        return TrainResult(
            self.out, best, self.history, self.evaluated, self.best_epoch, self.validated
        )

    @property
    def evaluated(self) -> torch.nn.Module:
        """The model that is validated, saved as ``model`` and exported: the moving average
        of the weights when the recipe keeps one, else the trained weights themselves."""
        return self.model if self.ema is None else self.ema.model

    def _evaluated_frozen(self) -> list[torch.nn.Module]:
        """:attr:`frozen`, as the same-named modules of :attr:`evaluated`."""
        if self.ema is None:
            return self.frozen
        names = {id(m): n for n, m in self.model.named_modules()}
        own = dict(self.ema.model.named_modules())
        return [own[names[id(m)]] for m in self.frozen]

    def train_epoch(self, steps: int, total_steps: int) -> dict:
        """One pass over the training data (at most ``steps`` optimiser steps); the epoch's row."""
        from rich.progress import TextColumn

        from detservo.progress import make_progress

        recipe, ctx = self.recipe, self.ctx
        if self.sampler is not None:
            self.sampler.set_epoch(self.epoch)
        train_mode(self.net, self.frozen)
        t0 = time.perf_counter()
        seen, loss_sum, n, lr = 0, 0.0, 0, 0.0
        progress = make_progress(
            TextColumn(
                "loss {task.fields[loss]:.3f} lr {task.fields[lr]:.2e} {task.fields[ips]:.1f} img/s"
            )
        )
        progress.disable = not ctx.is_main
        with progress:
            task = progress.add_task(
                f"epoch {self.epoch + 1}/{recipe.epochs}", total=steps, loss=0.0, lr=0.0, ips=0.0
            )
            for images, targets, _ in self.loader:
                if n >= steps:
                    break
                lr = learning_rate(
                    self.step, total_steps, steps, recipe.optimizer.lr, recipe.schedule
                )
                loss = self._step(images, targets, lr)
                self.step += 1
                n += 1
                seen += len(images)
                loss_sum += loss
                ips = seen * ctx.world_size / (time.perf_counter() - t0)
                progress.update(task, advance=1, loss=loss_sum / n, lr=lr, ips=ips)
                if not progress.console.is_terminal and ctx.is_main and n % 20 == 0:
                    # no live bar in a log file: a plain line every 20 steps instead
                    progress.console.print(
                        f"epoch {self.epoch + 1} step {n}/{steps} loss {loss_sum / n:.3f} lr {lr:.2e} {ips:.1f} img/s"
                    )
        epoch_s = time.perf_counter() - t0
        distributed.sync_buffers(ctx, self.model)
        mean_loss, ips = distributed.mean_over_ranks(ctx, [loss_sum / max(n, 1), seen / epoch_s])
        return {
            "epoch": self.epoch + 1,
            "step": self.step,
            "loss": mean_loss,
            "lr": lr,
            "images_per_s": ips * ctx.world_size,
            "epoch_s": epoch_s,
        }

    def _step(self, images, targets, lr: float) -> float:
        """One optimiser step at learning rate ``lr``; returns the loss (sum of the detector's losses)."""
        for group in self.optimizer.param_groups:
            group["lr"] = lr
        device = self.ctx.device
        images = [im.to(device) for im in images]
        targets = [{k: v.to(device) for k, v in t.items()} for t in targets]
        try:
            with torch.autocast(
                device.type, dtype=self.amp_dtype, enabled=self.amp_dtype is not None
            ):
                loss = sum(self.net(images, targets).values())
        except torch.OutOfMemoryError:
            b = self.recipe.batch_size
            raise DetservoError(
                f"out of memory at batch size {b}; try --batch-size {max(1, b // 2)}"
            ) from None
        value = loss.item()
        if not math.isfinite(value):
            raise DetservoError(
                f"training diverged: loss is {value} at step {self.step} (lower optimizer.lr?)"
            )
        self.optimizer.zero_grad(set_to_none=True)
        if self.scaler is not None:
            self.scaler.scale(loss).backward()
            self.scaler.step(self.optimizer)
            self.scaler.update()
        else:
            loss.backward()
            self.optimizer.step()
        if self.ema is not None:
            self.ema.update(self.model, self.step + 1)
        return value

    def recalibrate(self) -> None:
        """Precise BatchNorm statistics from ``recipe.bn_batches`` training batches (every rank,
        then rank 0's are broadcast), so that eval mode matches what the weights learnt."""
        recipe = self.recipe
        loader = self._loader(
            self.loader.dataset,
            shuffle=True,
            generator=torch.Generator().manual_seed(recipe.seed * 1000 + self.epoch),
        )
        models = [(self.model, self.frozen)]
        if self.ema is not None:
            models.append((self.ema.model, self._evaluated_frozen()))
        for model, frozen in models:
            recalibrate_batchnorm(model, loader, frozen, self.ctx.device, recipe.bn_batches)
            distributed.sync_buffers(self.ctx, model)

    def validate(self, row: dict) -> list[dict]:
        """Rank 0: predict the val split, add darknet and COCO mAP to ``row``; returns the predictions."""
        split = self.val_split
        if not self.ctx.is_main or not self.validated:
            return []
        predictions = self._predict_val(self.evaluated)
        metrics = evaluate(split, predictions, self.names)
        row.update(
            map50=metrics["darknet"]["0.5"]["map"],
            map75=metrics["darknet"]["0.75"]["map"],
            coco_map50=metrics["coco"]["0.5"]["map"],
            coco_map=metrics["coco"]["0.5:0.95"]["map"],
        )
        if self.ema is not None:  # the trained weights too, darknet mAP only
            gt, dets = group_by_class(split, self._predict_val(self.model), len(self.names))
            raw = darknet_block(gt, dets, self.names)
            row.update(raw_map50=raw["0.5"]["map"], raw_map75=raw["0.75"]["map"])
        return predictions

    def _predict_val(self, model: torch.nn.Module) -> list[dict]:
        return predict_split(
            model,
            self.val_split,
            self.ctx.device,
            batch_size=self.recipe.batch_size,
            autocast_dtype=self.amp_dtype,
        )

    def save(self, row: dict, improved: bool, predictions: list[dict]) -> None:
        """Rank 0: last.pt (and best.pt), the log rows, the curves and sample pictures."""
        if not self.ctx.is_main:
            return
        recipe = self.recipe
        state = {
            "model": self.evaluated.state_dict(),
            "model_name": recipe.model,
            "num_classes": len(self.names),
            "input_size": recipe.input_size,
            "optimizer": self.optimizer.state_dict(),
            "epoch": self.epoch,
            "step": self.step,
            "best_map": self.best,
            "best_epoch": self.best_epoch,
            "stale": self.stale,
            "history": self.history,
            "rng": _rng_state(self.generator),
            "recipe": to_dict(recipe),
            "spec": self.dataset.spec.to_dict(),
            "annotations_hash": self.ann_hash,
        }
        if self.ema is not None:
            state["train_model"] = self.model.state_dict()
        save_checkpoint(self.last_path, state)
        if improved:
            save_checkpoint(self.out / "weights" / "best.pt", state)
        self.log.epoch(row)
        plot_curves(self.history, self.out / "curves.png")
        if predictions:
            plot_samples(
                self.val_split,
                predictions,
                self.names,
                self.out / "samples.png",
                n=recipe.sample_images,
            )

    def _write_config(self) -> None:
        if not self.ctx.is_main:
            return
        (self.out / "weights").mkdir(parents=True, exist_ok=True)
        config = {
            "data": str(self.data),
            "world_size": self.ctx.world_size,
            "weights_note": self.weights_note,
            **to_dict(self.recipe),
        }
        (self.out / "config.yaml").write_text(
            yaml.safe_dump(config, sort_keys=False), encoding="utf-8"
        )


def _make_optimizer(model: torch.nn.Module, recipe: TrainRecipe) -> torch.optim.Optimizer:
    params = [p for p in model.parameters() if p.requires_grad]
    opt = recipe.optimizer
    if opt.name == "sgd":
        return torch.optim.SGD(
            params, lr=opt.lr, momentum=opt.momentum, weight_decay=opt.weight_decay
        )
    return torch.optim.AdamW(params, lr=opt.lr, weight_decay=opt.weight_decay)


def _epoch_scoring(history: list[dict], best: float) -> int | None:
    """The epoch whose score (val mAP@0.5, else minus the loss) is ``best``, for
    checkpoints that do not record it."""
    for row in history:
        if row.get("map50", -row["loss"]) == best:
            return row["epoch"]
    return None


def _schedule_note(saved: TrainRecipe, recipe: TrainRecipe, step: int, epoch: int) -> str | None:
    """A line for a resumed run whose number of epochs changed, or None."""
    if saved.epochs == recipe.epochs:
        return None
    note = (
        f"resuming after epoch {epoch}: training to epoch {recipe.epochs} (planned: {saved.epochs})"
    )
    if recipe.schedule.kind == "cosine":
        note += (
            f"; the cosine learning rate now decays over {recipe.epochs} epochs from step {step} on"
        )
    return note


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
        columns = METRIC_COLUMNS
        if not new:  # a run resumed from an older version keeps its file's columns
            with open(path, newline="", encoding="utf-8") as f:
                columns = tuple(next(csv.reader(f), METRIC_COLUMNS))
        with open(path, "a", newline="", encoding="utf-8") as f:
            writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
            if new:
                writer.writeheader()
            writer.writerow({k: row.get(k, "") for k in columns})
