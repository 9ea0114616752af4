"""The fine-tuning loop (``detservo train``), after torchvision's detection references.

One epoch: for each batch, loss = sum of the detector's losses, SGD/AdamW step at
the scheduled learning rate; then validation (darknet-style mAP at IoU 0.5 and
0.75 through :mod:`detservo.evaluation`), then, in this order, ``weights/best.pt``
(when mAP@0.5 improved), the epoch's row in ``metrics.csv`` and ``train_log.jsonl``,
curves and sample predictions as PNG, and last ``weights/last.pt``, the checkpoint
``--resume`` continues from, each written atomically. Training stops
after ``patience`` validations without improvement. Without a val split nothing is
validated and ``best.pt`` is the epoch of the lowest mean training loss.

Where a run starts and how it continues (the run folder, ``--resume``) is
:mod:`detservo.training.resume`; where its weights come from,
:mod:`detservo.training.init_weights`.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import random
import shutil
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

from detservo.atomic import append_whole, atomic_file
from detservo.config import to_dict
from detservo.datasets.canonical import load
from detservo.errors import DetservoError
from detservo.evaluation.metrics import darknet_block, evaluate, group_by_class
from detservo.training import distributed, resume
from detservo.training.batchnorm import recalibrate_batchnorm
from detservo.training.checkpoint import annotations_hash, load_checkpoint, save_checkpoint
from detservo.training.data import (
    BATCHNORM_PASS,
    TRAINING_PASS,
    DetectionDataset,
    check_split_for_training,
    collate,
    pass_seed,
)
from detservo.training.ema import WeightAverage
from detservo.training.freeze import apply_freeze, batchnorm_layers, train_mode
from detservo.training.init_weights import init_weights
from detservo.training.input_rule import input_rule_note
from detservo.training.multi_scale import MultiScale
from detservo.training.plots import plot_curves, plot_samples
from detservo.training.precision import autocast_dtype
from detservo.training.recipe import TrainRecipe, augment_digest
from detservo.training.registry import build_model, set_inference_limits, set_roi_samples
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
        if not self.history:
            return f"no epoch trained; {folder}"
        if self.best_epoch is None:
            return (
                f"no epoch validated: weights/last.pt holds epoch {self.last_epoch}, "
                f"no weights/best.pt; {folder}"
            )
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


class TrainingInterrupted(KeyboardInterrupt):
    """Ctrl-C (SIGINT) during a run: ``during`` says where (``"in epoch 2's training"``),
    ``epochs_saved`` how many epochs ``weights/last.pt`` holds (0: none written)."""

    def __init__(self, run_dir: Path, during: str, epochs_saved: int, epochs: int):
        super().__init__(during)
        self.run_dir, self.during = run_dir, during
        self.epochs_saved, self.epochs = epochs_saved, epochs

    @property
    def checkpoint(self) -> Path | None:
        return self.run_dir / "weights" / "last.pt" if self.epochs_saved else None

    def describe(self) -> str:
        """Where the run stands, one line."""
        if self.checkpoint is None:
            return f"interrupted {self.during}, before the run's first checkpoint: nothing saved"
        return (
            f"interrupted {self.during}; {self.checkpoint} holds epoch {self.epochs_saved} "
            f"of {self.epochs}"
        )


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
    :func:`~detservo.training.resume.resumed_recipe` allows. Ctrl-C raises
    :class:`TrainingInterrupted`.
    """
    if max_steps_per_epoch is not None and max_steps_per_epoch < 1:
        raise DetservoError(f"max steps per epoch must be >= 1, got {max_steps_per_epoch}")
    if recipe is None and not resume:
        raise DetservoError("a recipe is needed to start a run")
    ctx = distributed.setup()
    try:
        try:
            trainer = Trainer(
                ctx,
                Path(data),
                recipe,
                Path(out),
                resume,
                force,
                explicit_train,
                overrides or {},
                max_steps_per_epoch,
            )
        except KeyboardInterrupt:
            raise _interrupted_in_setup(Path(out)) from None
        return trainer.run()
    finally:
        distributed.teardown(ctx)


def _interrupted_in_setup(out: Path) -> TrainingInterrupted:
    """Ctrl-C before the first epoch began: the run folder is as it was (a resumed run's
    last.pt untouched)."""
    last = out / "weights" / "last.pt"
    epochs_saved = epochs = 0
    if last.is_file():
        checkpoint = load_checkpoint(last)
        epochs_saved = int(checkpoint.get("epoch", 0))
        epochs = int((checkpoint.get("recipe") or {}).get("epochs", epochs_saved))
    return TrainingInterrupted(out, "while setting the run up", epochs_saved, epochs)


class Trainer:
    """One run: set up model, optimiser and data (or restore them from ``last.pt``), then
    alternate :meth:`train_epoch`, :meth:`validate` and :meth:`save`."""

    def __init__(
        self,
        ctx,
        data: Path,
        recipe: TrainRecipe | None,
        out: Path,
        resuming: bool,
        force: bool,
        explicit_train: bool,
        overrides: Mapping[str, Any],
        max_steps: int | None = None,
    ):
        self.ctx, self.data, self.out = ctx, data, out
        self.dataset = load(data)
        self.names = self.dataset.class_names
        self.train_split = self.dataset["train"]
        check_split_for_training(self.train_split, data / "annotations" / "train.json")
        self.val_split = self.dataset.get("val")
        self.validated = self.val_split is not None and len(self.val_split) > 0
        self.ann_hash = annotations_hash(self.train_split.to_coco())
        self.last_path = out / "weights" / "last.pt"
        checkpoint = resume.checkpoint_to_resume(out, self.ann_hash, force) if resuming else None
        self.resume_note = self.nothing_left = None
        self.validate_last = self.made_folder = False
        self.resuming = checkpoint is not None
        if checkpoint:
            saved = resume.recipe_from_checkpoint(checkpoint["recipe"])
            recipe = resume.resumed_recipe(
                saved,
                recipe,
                overrides,
                out,
                checkpoint["epoch"],
                augment_sha256=checkpoint.get("augment_sha256"),
            )
            self.max_steps = resume.resumed_max_steps(checkpoint, max_steps, out)
            self.resume_note = resume.schedule_note(
                saved, recipe, checkpoint["step"], checkpoint["epoch"]
            )
            self.nothing_left = resume.nothing_left(checkpoint, recipe)
            self.validate_last = resume.last_epoch_unvalidated(checkpoint, recipe)
        else:
            recipe = _absolute_augment(recipe.replace(**overrides))
            self.max_steps = max_steps
            self.made_folder = not out.exists()
            resume.claim_run_folder(out, ctx.is_main)
        self.recipe = recipe
        self.augment_sha256 = augment_digest(recipe.augment)
        self.model = self._build_model(recipe)
        if checkpoint:
            self.model.load_state_dict(checkpoint.get("train_model", checkpoint["model"]))
            self.weights_note = f"resumed from {self.last_path}"
        else:
            self.weights_note = init_weights(self.model, recipe, self.dataset, explicit_train)
        self._place_model()
        self.multi_scale = None
        if recipe.multi_scale is not None:
            self.multi_scale = MultiScale(self.model, *recipe.multi_scale, recipe.seed)
        self.optimizer = _make_optimizer(self.model, recipe)
        self.ema = None
        if recipe.ema is not None:
            self.ema = WeightAverage(self.model, recipe.ema.decay, recipe.ema.ramp_steps)
            if checkpoint:
                self.ema.model.load_state_dict(checkpoint["model"])
        self.amp_dtype = autocast_dtype(recipe.precision, ctx.device)
        self.scaler = torch.amp.GradScaler("cuda") if self.amp_dtype == torch.float16 else None
        self.generator = torch.Generator()
        self.sampler, self.loader = self._make_loader()
        self.epoch, self.step, self.best, self.stale, self.history = 0, 0, -math.inf, 0, []
        self.best_epoch = None
        if checkpoint:
            self._restore(checkpoint)
        self.epochs_saved = self.epoch
        self.during = "while setting up"
        self.log = _Log(out, ctx.is_main)

    def _build_model(self, recipe: TrainRecipe) -> torch.nn.Module:
        """The recipe's model, randomly initialised from the recipe's seed."""
        torch.manual_seed(recipe.seed)
        random.seed(recipe.seed)
        np.random.seed(recipe.seed % 2**32)
        model = build_model(
            recipe.model,
            len(self.names),
            recipe.input_size,
            recipe.anchor_scales,
            input_width=recipe.input_width,
            iou_loss=recipe.iou_loss,
            letterbox=recipe.letterbox,
        )
        set_inference_limits(
            model, recipe.val_score_threshold, recipe.max_detections, recipe.proposals
        )
        if recipe.roi_samples is not None:
            set_roi_samples(model, recipe.roi_samples)
        return model

    def _place_model(self) -> None:
        """Freeze per the recipe, move the model to the device (and wrap it for DDP)."""
        recipe, ctx = self.recipe, self.ctx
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

    def _restore(self, checkpoint: dict) -> None:
        """The training state of a resumed run: optimiser, counters, history, random states."""
        self.optimizer.load_state_dict(checkpoint["optimizer"])
        self.epoch, self.step = checkpoint["epoch"], checkpoint["step"]
        self.stale, self.best = checkpoint["stale"], checkpoint["best_map"]
        self.history = checkpoint["history"]
        self.best_epoch = resume.best_epoch_of(checkpoint)
        resume.set_rng_state(checkpoint["rng"])
        if self.scaler is not None and "scaler" in checkpoint:
            self.scaler.load_state_dict(checkpoint["scaler"])

    def _make_loader(self):
        recipe, ctx = self.recipe, self.ctx
        train_data = DetectionDataset(
            self.train_split, recipe.augment, recipe.seed, recipe.mosaic, recipe.epochs
        )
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
        return torch.utils.data.DataLoader(
            dataset,
            batch_size=self.recipe.batch_size,
            num_workers=self.recipe.workers,
            collate_fn=collate,
            **kwargs,
        )

    def run(self) -> TrainResult:
        """Train the epochs left; Ctrl-C raises :class:`TrainingInterrupted`, a failed
        allocation a one-line DetservoError (:meth:`_out_of_memory`)."""
        self._keep_logged_epochs()
        if self.nothing_left and not self.validate_last:
            if self.ctx.is_main:
                sys.stderr.write(f"note: {self.nothing_left}\n")
            return self._result()
        try:
            if self.validate_last:
                return self._validate_last_epoch()
            return self._run()
        except KeyboardInterrupt:
            self.log.event({"event": "interrupted", "during": self.during})
            raise TrainingInterrupted(
                self.out, self.during, self.epochs_saved, self.recipe.epochs
            ) from None
        except RuntimeError as exc:  # torch.OutOfMemoryError is one
            if not _is_allocation_failure(exc):
                raise
            raise self._out_of_memory(exc) from None

    def _keep_logged_epochs(self) -> None:
        """A resumed run's logs hold the epochs of its last.pt, no more: the rows of an
        epoch whose last.pt was not written (a failed write) are dropped, as the epoch is
        trained again."""
        if self.epoch == 0:
            return
        dropped = self.log.keep_epochs(self.epoch)
        if dropped and self.ctx.is_main:
            line = (
                f"the logs' rows of epoch {', '.join(map(str, dropped))} were dropped: "
                f"{self.last_path} holds epoch {self.epoch}, the run continues from it"
            )
            self.log.event({"event": "log_cut", "epochs": dropped, "note": line})
            sys.stderr.write(f"note: {line}\n")

    def _out_of_memory(self, exc: RuntimeError) -> DetservoError:
        """One line for a failed allocation, naming the recipe's batch size and input size;
        the run folder is removed when this run made it and no checkpoint was saved."""
        recipe = self.recipe
        size = recipe.input_size
        if recipe.input_width is not None:
            size = f"{recipe.input_size} x {recipe.input_width}"
        b = recipe.batch_size
        where = "GPU memory" if isinstance(exc, torch.OutOfMemoryError) else "memory"
        lower = f"batch_size (--batch-size {b // 2}) or input_size" if b > 1 else "input_size"
        line = (
            f"out of {where} {self.during} at batch_size {b} and input_size {size}: lower "
            f"{lower} in the recipe"
        )
        if self.epochs_saved == 0 and self.ctx.is_main and not self.resuming:
            line += f"; nothing saved, {self._undo_run_folder()}"
        return DetservoError(line)

    def _undo_run_folder(self) -> str:
        """Remove what this run, stopped before its first checkpoint, wrote: the run folder
        when it made it, else its files (an empty folder stays empty); says which."""
        if self.made_folder:
            shutil.rmtree(self.out, ignore_errors=True)
            return f"{self.out} removed"
        for name in resume.RUN_FILES:
            (self.out / name).unlink(missing_ok=True)
        with contextlib.suppress(OSError):
            (self.out / "weights").rmdir()
        return f"the run's files removed from {self.out}"

    def _validate_last_epoch(self) -> TrainResult:
        """A resumed run whose epochs are all trained but whose last epoch was trained
        under a plan of more epochs, so not validated: validate it as the last epoch of a
        run is, and save its rows, best.pt (when improved) and last.pt."""
        epoch, recipe = self.epoch, self.recipe
        if self.ctx.is_main:
            sys.stderr.write(
                f"note: the run has trained {epoch} of {recipe.epochs} epochs; epoch {epoch} "
                f"was not validated (val_every {recipe.val_every}): validating it as the "
                "last epoch\n"
            )
        self._write_config()
        self.log.event({"event": "validate_last", "epoch": epoch})
        row = dict(self.history[-1])
        improved, predictions = self._validate_epoch(epoch, row)
        self.history[-1] = row
        self.log.keep_epochs(epoch - 1)
        self.during = f"while saving epoch {epoch}"
        self.save(row, improved, predictions)
        distributed.barrier(self.ctx)
        return self._end()

    def _validate_epoch(self, epoch: int, row: dict) -> tuple[bool, list[dict]]:
        """BatchNorm re-estimation and validation of ``epoch`` into ``row``; whether its
        score (val mAP@0.5, else minus the loss) is the best so far, and the predictions."""
        self.during = f"in epoch {epoch}'s BatchNorm re-estimation"
        self.recalibrate()
        self.during = f"in epoch {epoch}'s validation"
        predictions = self.validate(row)
        score = row.get("map50", -row["loss"])
        improved = score > self.best
        self.best, self.stale = (score, 0) if improved else (self.best, self.stale + 1)
        if improved:
            self.best_epoch = epoch
        return improved, predictions

    def _run(self) -> TrainResult:
        recipe = self.recipe
        steps = (
            len(self.loader) if self.max_steps is None else min(len(self.loader), self.max_steps)
        )
        self._write_config()
        rule = input_rule_note(recipe, self.dataset["train"])
        if rule and self.ctx.is_main:
            sys.stderr.write(f"note: {rule}\n")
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
                "input_rule": rule,
            }
        )
        while self.epoch < recipe.epochs:
            if self.stale >= recipe.patience:
                self.log.event(
                    {"event": "early_stop", "epoch": self.epoch, "best_map50": self.best}
                )
                break
            epoch = self.epoch + 1
            self.during = f"in epoch {epoch}'s training"
            row = self.train_epoch(steps, steps * recipe.epochs)
            self.epoch = epoch
            improved, predictions = False, []
            if epoch % recipe.val_every == 0 or epoch == recipe.epochs:
                improved, predictions = self._validate_epoch(epoch, row)
            self.history.append(row)
            self.during = f"while saving epoch {epoch}"
            self.save(row, improved, predictions)
            distributed.barrier(self.ctx)
        return self._end()

    def _end(self) -> TrainResult:
        self.during = "after the last epoch"
        result = self._result()
        self.log.event(
            {
                "event": "end",
                "best_map50": result.best_map50,
                "best_epoch": self.best_epoch,
                "validated": self.validated,
                "epochs": len(self.history),
            }
        )
        return result

    def _result(self) -> TrainResult:
        best = self.best if self.validated and self.best_epoch is not None else None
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
        # the data order and each image's augmentation follow from (seed, epoch) alone
        self.generator.manual_seed(pass_seed(recipe.seed, self.epoch, TRAINING_PASS))
        self.loader.dataset.set_pass(self.epoch, TRAINING_PASS)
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
        scale = self.multi_scale.at(self.step) if self.multi_scale else contextlib.nullcontext()
        autocast = torch.autocast(
            device.type, dtype=self.amp_dtype, enabled=self.amp_dtype is not None
        )
        with scale, autocast:
            loss = sum(self.net(images, targets).values())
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
        dataset = self.loader.dataset
        dataset.set_pass(self.epoch, BATCHNORM_PASS)
        loader = self._loader(
            dataset,
            shuffle=True,
            generator=torch.Generator().manual_seed(
                pass_seed(recipe.seed, self.epoch, BATCHNORM_PASS)
            ),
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
        """Rank 0, in this order: best.pt (when the score improved), the log rows, the curves
        and sample pictures, then last.pt. A write that fails leaves last.pt at the epoch
        before, so ``--resume`` trains this epoch again (and :meth:`_Log.keep_epochs` drops
        the rows of epochs after last.pt's)."""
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
            "rng": resume.rng_state(),
            "recipe": to_dict(recipe),
            "spec": self.dataset.spec.to_dict(),
            "annotations_hash": self.ann_hash,
            "augment_sha256": self.augment_sha256,
            "max_steps_per_epoch": self.max_steps,
        }
        if self.ema is not None:
            state["train_model"] = self.model.state_dict()
        if self.scaler is not None:  # fp16 loss scaling, part of the optimiser state
            state["scaler"] = self.scaler.state_dict()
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
        # last.pt is what --resume continues from: written once the epoch's other files are
        save_checkpoint(self.last_path, state)
        self.epochs_saved = self.epoch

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
        with atomic_file(self.out / "config.yaml") as tmp:
            tmp.write_text(yaml.safe_dump(config, sort_keys=False), encoding="utf-8")


_ALLOCATION_FAILED = ("DefaultCPUAllocator", "can't allocate memory", "out of memory")


def _is_allocation_failure(exc: RuntimeError) -> bool:
    """Whether torch failed to allocate a tensor (CPU allocator or CUDA out of memory)."""
    if isinstance(exc, torch.OutOfMemoryError):
        return True
    return any(words in str(exc) for words in _ALLOCATION_FAILED)


def _absolute_augment(recipe: TrainRecipe) -> TrainRecipe:
    """``recipe`` with its augmentation recipe's path made absolute (from the working folder)."""
    if recipe.augment is None or Path(recipe.augment).is_absolute():
        return recipe
    return recipe.replace(augment=str(Path(recipe.augment).resolve()))


def _make_optimizer(model: torch.nn.Module, recipe: TrainRecipe) -> torch.optim.Optimizer:
    params = [p for p in model.parameters() if p.requires_grad]
    opt = recipe.optimizer
    if opt.name == "sgd":
        return torch.optim.SGD(
            params, lr=opt.lr, momentum=opt.momentum, weight_decay=opt.weight_decay
        )
    return torch.optim.AdamW(params, lr=opt.lr, weight_decay=opt.weight_decay)


class _Log:
    """metrics.csv (a row per epoch) and train_log.jsonl (every event), rank 0 only."""

    def __init__(self, out: Path, enabled: bool):
        self.out, self.enabled = out, enabled

    def event(self, record: dict) -> None:
        if self.enabled:
            line = json.dumps({"time": time.time(), **record}, default=str) + "\n"
            append_whole(self.out / "train_log.jsonl", line)

    def keep_epochs(self, last: int) -> list[int]:
        """Drop the rows of epochs after ``last`` (those of a run whose last.pt was not
        written after them) from metrics.csv and train_log.jsonl, each file replaced
        whole; returns the epochs dropped."""
        if not self.enabled:
            return []
        dropped = set()
        log = self.out / "train_log.jsonl"
        if log.is_file():
            lines = log.read_text(encoding="utf-8").splitlines(keepends=True)
            later = [_epoch_of_event(line, last) for line in lines]
            kept = [line for line, epoch in zip(lines, later, strict=True) if epoch is None]
            dropped.update(epoch for epoch in later if epoch is not None)
            if len(kept) < len(lines):
                _replace_text(log, "".join(kept))
        metrics = self.out / "metrics.csv"
        if metrics.is_file():
            with open(metrics, newline="", encoding="utf-8") as f:
                rows = list(csv.reader(f))
            kept = rows[:1] + [r for r in rows[1:] if not _later_epoch(r, last)]
            dropped.update(int(r[0]) for r in rows[1:] if _later_epoch(r, last))
            if len(kept) < len(rows):
                text = io.StringIO(newline="")
                csv.writer(text).writerows(kept)
                _replace_text(metrics, text.getvalue())
        return sorted(dropped)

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
        text = io.StringIO(newline="")
        writer = csv.DictWriter(text, fieldnames=columns, extrasaction="ignore")
        if new:
            writer.writeheader()
        writer.writerow({k: row.get(k, "") for k in columns})
        append_whole(path, text.getvalue())


def _epoch_of_event(line: str, last: int) -> int | None:
    """The epoch of a train_log.jsonl line that records an epoch after ``last``, else None."""
    try:
        record = json.loads(line)
    except ValueError:
        return None
    if not isinstance(record, dict) or record.get("event") != "epoch":
        return None
    epoch = record.get("epoch")
    return epoch if isinstance(epoch, int) and epoch > last else None


def _later_epoch(row: list[str], last: int) -> bool:
    """Whether a metrics.csv row (epoch first) is of an epoch after ``last``."""
    try:
        return int(row[0]) > last
    except (IndexError, ValueError):
        return False


def _replace_text(path: Path, text: str) -> None:
    with atomic_file(path) as tmp:
        tmp.write_text(text, encoding="utf-8", newline="")
