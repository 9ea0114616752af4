"""Checkpoints: plain data only, written atomically, loaded with ``weights_only=True``.

A checkpoint is a dict of tensors, numbers, strings, lists and dicts:

- ``model``: the state dict; ``model_name``, ``num_classes`` (dataset classes, no background), ``input_size``;
- ``optimizer`` state, ``step`` (optimiser steps done; the learning-rate schedule is a
  pure function of it), ``epoch`` (epochs completed), ``best_map``, ``history``;
- ``rng``: torch, Python and the data order generator's states;
- ``recipe`` (the resolved config), ``spec`` (the dataset spec: classes and sizes),
  ``annotations_hash`` (of the training annotations, to refuse resuming on other data).

Nothing in it needs code to unpickle, so :func:`load_checkpoint` uses
``torch.load(weights_only=True)`` and refuses anything else with a clear message.
"""

from __future__ import annotations

import hashlib
import json
import pickle
from pathlib import Path
from typing import Any

import torch

from detservo.atomic import atomic_file
from detservo.errors import DetservoError

FORMAT = "detservo-checkpoint/1"


def save_checkpoint(path: str | Path, state: dict[str, Any]) -> None:
    with atomic_file(path) as tmp:
        torch.save({"format": FORMAT, **state}, tmp)


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a checkpoint (ours, or a bare state dict) without running any pickled code."""
    path = Path(path)
    if not path.is_file():
        raise DetservoError("checkpoint not found", where=path)
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else exc.__class__.__name__
        raise DetservoError(
            f"refused: not a plain-data checkpoint, loading it would run code ({first[:160]})",
            where=path,
        ) from None
    except (RuntimeError, EOFError, ValueError) as exc:
        raise DetservoError(
            f"not a readable torch checkpoint ({str(exc).splitlines()[0][:160]})", where=path
        ) from None
    if not isinstance(data, dict):
        raise DetservoError("checkpoint is not a dict", where=path)
    return data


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
