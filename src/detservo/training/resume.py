"""The rules of a run folder: what a new run may start in, and how a run is resumed.

A new run needs a new or empty folder, or one an earlier run left before its first
checkpoint (no ``weights/*.pt``: it is started over, :func:`claim_run_folder`). A folder
that holds ``weights/last.pt`` is continued only with ``--resume``
(:func:`checkpoint_to_resume`), under the recipe saved in it: the recipe the command
resolves to (its recipe file with the command-line values applied, or the saved recipe
with them) must equal the saved one except for :data:`RESUME_MAY_CHANGE`
(:func:`resumed_recipe`), so that repeating the command that started a run, with
``--resume``, always continues it. The augmentation recipe is saved by its absolute path
and compared by its content (:func:`resumed_augment`), so that the run resumes from any
working folder and under any path to the same file; ``--max-steps`` is part of the run
(:func:`resumed_max_steps`).

What makes a resumed run end with the weights of an uninterrupted one, bit for bit: the
checkpoint holds the model, the optimiser state, the step and epoch counters and the
global random states (torch, Python, NumPy: :func:`rng_state`); the data order and the
augmentation are functions of (seed, epoch, image index) alone
(:func:`detservo.training.data.pass_seed`), so an epoch replays the same whatever ran
before it in the process.
"""

from __future__ import annotations

import json
import random
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from detservo.config import from_dict, to_dict
from detservo.errors import ConfigError, DetservoError
from detservo.training.checkpoint import load_checkpoint
from detservo.training.recipe import TrainRecipe, augment_digest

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


def claim_run_folder(out: Path, is_main: bool) -> None:
    """Refuse an ``out`` that holds a checkpoint or other files; clear the files of a
    run that stopped before its first checkpoint, so that it starts over."""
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
            f"--out holds files that are not a run's ({stray[0]}); choose a new or empty folder",
            where=out,
        )
    left = [out / n for n in sorted(RUN_FILES) if (out / n).exists()]
    if left and is_main:
        for path in left:
            path.unlink()
        sys.stderr.write(
            f"note: {out}: an earlier run stopped before its first checkpoint; starting it over\n"
        )


def checkpoint_to_resume(out: Path, ann_hash: str, force: bool) -> dict:
    """``out/weights/last.pt`` with its training state, checked against the training
    annotations (hash ``ann_hash``; ``force`` accepts others)."""
    last = out / "weights" / "last.pt"
    if not out.is_dir():
        raise DetservoError("no run to resume: the folder does not exist", where=out)
    if not last.is_file():
        raise DetservoError(
            f"no checkpoint to resume: {stopped_before_first_checkpoint(out)}; run the same "
            "command without --resume to start it over",
            where=last,
        )
    checkpoint = load_checkpoint(last, resume=True)
    if checkpoint.get("annotations_hash") != ann_hash and not force:
        raise DetservoError(
            "the training annotations differ from the ones this run started with "
            "(annotation hash mismatch); pass --force to resume anyway",
            where=last,
        )
    return checkpoint


def stopped_before_first_checkpoint(out: Path) -> str:
    """What the run log of a run without a checkpoint says of how it ended: interrupted
    in epoch 1's training or in its validation, or (no word in the log) stopped before
    weights/last.pt, which is written once epoch 1 and its validation are done."""
    stop = _last_event(out / "train_log.jsonl", "interrupted")
    if stop is None:
        return (
            "the run stopped before its first checkpoint (weights/last.pt is written when "
            "epoch 1 and its validation are done)"
        )
    return (
        f"the run was interrupted {stop.get('during', 'in epoch 1')}, before its first checkpoint"
    )


def _last_event(log: Path, name: str) -> dict | None:
    if not log.is_file():
        return None
    found = None
    for line in log.read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            record = json.loads(line)
        except ValueError:
            continue
        if isinstance(record, dict) and record.get("event") == name:
            found = record
    return found


def resumed_recipe(
    saved: TrainRecipe,
    given: TrainRecipe | None,
    overrides: Mapping[str, Any],
    where,
    epochs_done: int,
    augment_sha256: str | None = None,
) -> TrainRecipe:
    """The recipe a resumed run continues under: the ``saved`` one, with the values in
    :data:`RESUME_MAY_CHANGE` taken from what this command resolves to, ``given`` (a
    recipe passed again; None: the saved one) with ``overrides`` (command-line values)
    applied. Any other difference from the saved recipe is refused, with the reason.

    The augmentation recipe is compared by content (:func:`resumed_augment`) when the
    checkpoint holds its digest ``augment_sha256``, else by path.

    More or fewer epochs are safe because the learning rate is a pure function of the
    optimiser step and the planned total (:mod:`detservo.training.schedule`): from the
    resumed step on, the run follows the schedule of a run planned for the new number of
    epochs (a step schedule's milestones are epochs and do not move; a cosine is
    re-spread over the new total, so its rate at the resumed step changes once).
    """
    given_overrides = {k: v for k, v in overrides.items() if v is not None}
    try:
        resolved = (given or saved).replace(**given_overrides)
    except ConfigError as exc:
        raise DetservoError(exc.problem, where=where) from None
    saved_values, resolved_values = to_dict(saved), to_dict(resolved)
    changes: dict[str, Any] = {}
    if augment_sha256 is not None:
        changes["augment"] = resumed_augment(saved.augment, resolved.augment, augment_sha256, where)
    for key, value in resolved_values.items():
        if value == saved_values[key] or key in changes:
            continue
        if key in RESUME_MAY_CHANGE:
            changes[key] = getattr(resolved, key)
            continue
        if key in given_overrides:
            asked = f"--{key.replace('_', '-')} {value}"
        else:
            asked = f"{key} {value!r} in the recipe"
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
    return saved.replace(**changes)


def resumed_augment(saved: str | None, given: str | None, saved_sha256: str, where) -> str | None:
    """The augmentation recipe a resumed run reads: ``given`` (the one this command
    resolves to; the saved path when no recipe is passed again) when its content is that
    of the run's (digest ``saved_sha256``), wherever it lies. A missing file, or one that
    gives another augmentation (edited since the run started, or another file), is
    refused with the reason."""
    if given is None or saved is None:
        if given == saved:
            return None
        asked = "no augment" if given is None else f"augment {given!r}"
        raise DetservoError(
            f"--resume continues the run under its saved recipe: {asked} in the recipe "
            f"differs from the run's {saved!r} (the run so far was augmented by it); start a "
            "new run in another --out to change it",
            where=where,
        )
    if not Path(given).is_file():
        raise DetservoError(
            f"the run's augmentation recipe {given} is not found; pass --recipe with a "
            "recipe whose augment file gives the same augmentation",
            where=where,
        )
    if augment_digest(given) != saved_sha256:
        raise DetservoError(
            f"--resume continues the run under its saved recipe: the augmentation recipe "
            f"{given} gives another augmentation than the run started with (edited since, "
            "or another file: its values differ; the run so far was augmented by it); "
            "start a new run in another --out to change it",
            where=where,
        )
    return str(Path(given).resolve())


def resumed_max_steps(checkpoint: dict, given: int | None, where) -> int | None:
    """The cap on steps per epoch of a resumed run: the run's own (``--max-steps`` is part
    of the run, as the batch size is); ``given`` must be None or equal to it. A checkpoint
    that does not record it takes ``given``."""
    if "max_steps_per_epoch" not in checkpoint:
        return given
    saved = checkpoint["max_steps_per_epoch"]
    if given is not None and given != saved:
        theirs = "no cap" if saved is None else saved
        raise DetservoError(
            f"--resume continues the run under its saved recipe: --max-steps {given} differs "
            f"from the run's {theirs} (the step count and the learning-rate schedule were "
            "made with it); start a new run in another --out to change it",
            where=where,
        )
    return saved


def last_epoch_unvalidated(checkpoint: dict, recipe: TrainRecipe) -> bool:
    """Whether a resumed run ends at the checkpoint's epoch (``recipe.epochs`` of them are
    done) though that epoch was not validated: it was trained under a plan of more epochs
    (validation every ``val_every``, and after the planned last), so its score, and best.pt,
    are still to be made. The checkpoint's recipe is the one that epoch was trained under."""
    done = checkpoint["epoch"]
    if done == 0 or done != recipe.epochs:
        return False
    planned = recipe_from_checkpoint(checkpoint["recipe"])
    return done % planned.val_every != 0 and done != planned.epochs


def nothing_left(checkpoint: dict, recipe: TrainRecipe) -> str | None:
    """Why a resumed run has no epoch left to train (one line), or None: it has trained
    ``recipe.epochs`` epochs, or it stopped early after ``patience`` validations without
    a better score."""
    done = checkpoint["epoch"]
    if done >= recipe.epochs:
        return (
            f"nothing left to do: the run has trained {done} of {recipe.epochs} epochs "
            f"(pass --epochs N with N > {done} to train on)"
        )
    if checkpoint["stale"] >= recipe.patience:
        return (
            f"nothing left to do: the run stopped early after epoch {done}, "
            f"{recipe.patience} validations without a better val mAP@0.5 (patience)"
        )
    return None


def schedule_note(saved: TrainRecipe, recipe: TrainRecipe, step: int, epoch: int) -> str | None:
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


def recipe_from_checkpoint(saved: dict) -> TrainRecipe:
    """The resolved recipe a checkpoint was trained under."""
    return from_dict(TrainRecipe, saved, where="checkpoint recipe")


def best_epoch_of(checkpoint: dict) -> int | None:
    """The epoch saved as best.pt: recorded, or for older checkpoints the epoch whose score
    (val mAP@0.5, else minus the loss) is the best one."""
    if "best_epoch" in checkpoint:
        return checkpoint["best_epoch"]
    for row in checkpoint["history"]:
        if row.get("map50", -row["loss"]) == checkpoint["best_map"]:
            return row["epoch"]
    return None


def rng_state() -> dict:
    """The process's global random states (torch, Python, NumPy)."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    return {
        "torch": torch.get_rng_state(),
        "python": random.getstate(),
        "numpy": {
            "kind": kind,
            "keys": torch.from_numpy(keys.astype(np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "gauss": float(gauss),
        },
    }


def set_rng_state(state: dict) -> None:
    """Restore what :func:`rng_state` saved (a state without NumPy's leaves it as it is)."""
    torch.set_rng_state(state["torch"])
    random.setstate(_as_python_state(state["python"]))
    saved = state.get("numpy")
    if saved is not None:
        keys = saved["keys"].numpy().astype(np.uint32)
        np.random.set_state((saved["kind"], keys, saved["pos"], saved["has_gauss"], saved["gauss"]))


def _as_python_state(state) -> tuple:
    """``random.getstate()`` back from a checkpoint, where its tuples may be lists."""
    version, internal, gauss = state
    return (version, tuple(internal), gauss)
