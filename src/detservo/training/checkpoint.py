"""Checkpoints: plain data only, written atomically, loaded with ``weights_only=True``.

A checkpoint is a dict of tensors, numbers, strings, lists and dicts:

- ``model``: the state dict; ``model_name``, ``num_classes`` (dataset classes, no background), ``input_size``;
- ``optimizer`` state, ``step`` (optimiser steps done; the learning-rate schedule is a
  pure function of it), ``epoch`` (epochs completed), ``best_map``, ``history``;
- ``rng``: the global random states (torch, Python, NumPy; the data order and each
  image's augmentation follow from the seed and the epoch, :mod:`detservo.training.resume`),
  and for fp16 runs ``scaler``, the loss scaler's state;
- ``recipe`` (the resolved config, its ``augment`` an absolute path), ``spec`` (the
  dataset spec: classes and sizes), ``annotations_hash`` (of the training annotations, to
  refuse resuming on other data), ``augment_sha256`` (of the augmentation recipe's parsed
  values, to refuse resuming with another augmentation), ``max_steps_per_epoch``
  (``--max-steps``, None for whole epochs).

Nothing in it needs code to unpickle, so :func:`load_checkpoint` uses
``torch.load(weights_only=True)`` and refuses anything else with a clear message.
Each refusal is one :class:`~detservo.errors.DetservoError` naming the file: an empty
file; a file that is neither a zip archive (torch's format) nor a pickle; a torch file
that is corrupt; one whose pickle would need code to load; and, for a checkpoint in
this format, a missing or wrongly typed ``model``, ``model_name``, ``num_classes``,
``input_size`` or ``spec`` (:func:`check_checkpoint`; :func:`check_resume_state` for the
training state that ``--resume`` needs).
"""

from __future__ import annotations

import hashlib
import json
import pickle
import re
import warnings
from pathlib import Path
from typing import Any

import torch

from detservo.atomic import atomic_file
from detservo.errors import DetservoError

FORMAT = "detservo-checkpoint/1"
RESUME_KEYS = ("optimizer", "epoch", "step", "best_map", "stale", "history", "rng", "recipe")
_ZIP_MAGIC = b"PK\x03\x04"
_PICKLE_PROTOCOL = 0x80
_TORCH_WRITE_FAILED = re.compile(
    r"inline_container|PytorchStreamWriter|file write failed|cannot be opened"
)
_CODE_WORDS = re.compile(r"GLOBAL|global|reduce|REDUCE|BUILD|allowlist|add_safe_globals")


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> None:
    """Write ``state`` to ``path``, whole or not at all (:func:`detservo.atomic.atomic_file`).

    A write that fails (a full disk, a read-only folder) is one DetservoError naming
    ``path``, which is left as it was: an OSError through the atomic helper, and torch's
    own report of a failed write (a RuntimeError from its zip writer, inline_container.cc)
    here."""
    with atomic_file(path) as tmp:
        try:
            torch.save({"format": FORMAT, **state}, tmp)
        except RuntimeError as exc:
            if not _TORCH_WRITE_FAILED.search(str(exc)):
                raise
            raise DetservoError(
                f"cannot be written (torch: {_first_line(exc)}; is the disk full?); "
                "nothing was written to it",
                where=path,
            ) from None


def load_checkpoint(path: str | Path, resume: bool = False) -> dict[str, Any]:
    """Load a checkpoint (ours, or a bare state dict) without running any pickled code.

    Ours is checked by :func:`check_checkpoint`, and with ``resume`` also by
    :func:`check_resume_state`."""
    path = Path(path)
    if not path.is_file():
        raise DetservoError("checkpoint not found", where=path)
    with open(path, "rb") as f:
        head = f.read(4)
    if not head:
        raise DetservoError("not a checkpoint: the file is empty", where=path)
    if head != _ZIP_MAGIC and head[0] != _PICKLE_PROTOCOL:
        raise DetservoError(
            "not a checkpoint: neither a zip archive (torch.save's format) nor a pickle; "
            "another kind of file, or corrupt",
            where=path,
        )
    try:
        with warnings.catch_warnings():  # torch warns of pickle protocols it may not read
            warnings.simplefilter("ignore")
            data = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        detail = _unpickling_detail(exc)
        if _CODE_WORDS.search(detail):
            raise DetservoError(
                f"refused: not a plain-data checkpoint, loading it would run code ({detail})",
                where=path,
            ) from None
        raise DetservoError(
            f"not a checkpoint, or a corrupt one: its pickle data is unreadable ({detail})",
            where=path,
        ) from None
    except Exception as exc:  # torch reports a damaged file in several exception types
        raise DetservoError(
            f"not a checkpoint, or a corrupt one ({_first_line(exc)})", where=path
        ) from None
    if not isinstance(data, dict):
        raise DetservoError("checkpoint is not a dict", where=path)
    if data.get("format") == FORMAT:
        check_checkpoint(data, path)
        if resume:
            check_resume_state(data, path)
    return data


def check_checkpoint(data: dict[str, Any], where: str | Path) -> None:
    """Refuse (one line) a checkpoint of this format that lacks, or mistypes, what a model
    is rebuilt from: ``model`` (tensors by name), ``model_name``, ``num_classes``,
    ``input_size``, ``spec`` (with ``num_classes`` named classes)."""
    missing = [
        k for k in ("model", "model_name", "num_classes", "input_size", "spec") if k not in data
    ]
    if missing:
        raise DetservoError(
            f"checkpoint lacks {', '.join(missing)} (a detservo checkpoint has model, "
            "model_name, num_classes, input_size and spec)",
            where=where,
        )
    model = data["model"]
    if not (
        isinstance(model, dict)
        and model
        and all(isinstance(v, torch.Tensor) for v in model.values())
    ):
        _bad_field("model", "a non-empty dict of tensors", where)
    if not isinstance(data["model_name"], str) or not data["model_name"]:
        _bad_field("model_name", "a torchvision model name", where)
    for key in ("num_classes", "input_size"):
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            _bad_field(key, f"an integer >= 1, not {value!r}"[:120], where)
    spec = data["spec"]
    classes = spec.get("classes") if isinstance(spec, dict) else None
    if not (
        isinstance(classes, list)
        and all(isinstance(c, dict) and isinstance(c.get("name"), str) for c in classes)
    ):
        _bad_field("spec", "a dataset spec with a list of named classes", where)
    if len(classes) != data["num_classes"]:
        _bad_field(
            "spec", f"{data['num_classes']} classes (num_classes), it has {len(classes)}", where
        )
    recipe = data.get("recipe")
    if recipe is not None and not isinstance(recipe, dict):
        _bad_field("recipe", "a dict (the resolved recipe) or absent", where)


def check_resume_state(data: dict[str, Any], where: str | Path) -> None:
    """Refuse (one line) a checkpoint without the training state a resumed run restores."""
    missing = [k for k in RESUME_KEYS if k not in data]
    if missing:
        raise DetservoError(
            f"checkpoint lacks {', '.join(missing)}: it holds weights, not the training state "
            "a resumed run needs (detservo train writes it to weights/last.pt)",
            where=where,
        )
    for key in ("optimizer", "rng", "recipe"):
        if not isinstance(data[key], dict):
            _bad_field(key, "a dict (the optimiser state, random states, resolved recipe)", where)
    for key in ("epoch", "step", "stale"):
        value = data[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            _bad_field(key, f"an integer >= 0, not {value!r}"[:120], where)
    if not isinstance(data["history"], list):
        _bad_field("history", "a list of epoch rows", where)


def _bad_field(key: str, what: str, where) -> None:
    raise DetservoError(f"checkpoint field {key} must be {what}", where=where)


def _first_line(exc: BaseException) -> str:
    """The first sentence of an exception's message (else its type name), at most 160 characters."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return lines[0].split(". ")[0][:160] if lines else type(exc).__name__


def _unpickling_detail(exc: BaseException) -> str:
    """The informative line of torch's weights-only refusal, without its boilerplate."""
    boiler = ("Weights only load failed", "Please file an issue", "Check the documentation")
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    lines = [line for line in lines if not line.startswith(boiler)]
    text = " ".join(lines).replace("WeightsUnpickler error:", "").strip()
    return (text or type(exc).__name__)[:160]


def model_state(checkpoint: dict[str, Any]) -> dict[str, torch.Tensor]:
    """The model weights of one of our checkpoints, or the dict itself for a plain state dict."""
    if checkpoint.get("format") == FORMAT:
        return checkpoint["model"]
    return {k: v for k, v in checkpoint.items() if isinstance(v, torch.Tensor)}


def annotations_hash(coco: dict) -> str:
    """SHA-256 of a split's images and annotations (canonical JSON), to recognise the data."""
    blob = json.dumps(
        {"images": coco["images"], "annotations": coco["annotations"]}, sort_keys=True
    )
    return hashlib.sha256(blob.encode()).hexdigest()
