"""Training recipes: strict YAML (``training/*.yaml``) -> :class:`TrainRecipe`.

Every key is checked (unknown keys are errors naming the key and the file), every
number against its range (:data:`RANGES`: what one machine can hold, so that a typo
such as ``input_size: 1000000`` is refused when the recipe is read, before a run
folder exists), the model name against the models detservo builds; the command line
may override a few (model, weights, train, epochs, batch size, precision, workers).

A recipe is YAML 1.1 as PyYAML reads it, except that a number in exponent form without
a dot (``lr: 3e-3``) is a float, as YAML 1.2 and the user who wrote it mean.

:data:`DEFAULT_RECIPE` (``fast.yaml``, the fast tier, with ``augment-synth.yaml``) ships
inside the package, so ``detservo train`` without ``--recipe`` works from any folder;
``training/fast.yaml`` and ``training/augment-synth.yaml`` in the repository are the
same files (a test holds them equal).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from detservo.config import SafeLoader, from_dict, read_yaml, to_dict
from detservo.errors import ConfigError
from detservo.resources import shipped

TrainMode = Literal["head", "head+neck", "all"]

DEFAULT_RECIPE = shipped("training") / "fast.yaml"
"""The recipe of ``detservo train`` without ``--recipe``: the fast tier."""

RANGES: dict[str, tuple[int, int]] = {
    "epochs": (1, 100_000),
    "batch_size": (1, 1024),
    "input_size": (1, 4096),
    "input_width": (1, 4096),
    "patience": (1, 100_000),
    "val_every": (1, 100_000),
    "bn_batches": (0, 100_000),
    "workers": (0, 256),
    "seed": (0, 2**32 - 1),
    "max_detections": (1, 10_000),
    "sample_images": (0, 64),
    "roi_samples": (1, 100_000),
    "proposals": (1, 100_000),
}
"""Allowed [low, high] of the recipe's integers: a 4096 px input side is a 200 MB float
image, 1024 images a batch, 256 loader processes; beyond that no machine trains."""

MAX_STEPS = 10_000_000
"""Most optimiser steps a schedule counts (warm-up, EMA ramp)."""
MAX_LR = 10.0
"""Largest peak learning rate (a rate above 1 already diverges with SGD and AdamW)."""


def _in_range(name: str, value: float, low: float, high: float) -> None:
    if not low <= value <= high:
        raise ValueError(f"{name} must be in [{low}, {high}], got {value}")


@dataclass(frozen=True)
class OptimizerConfig:
    """SGD (momentum, Nesterov off) or AdamW; ``lr`` is the peak learning rate after warm-up."""

    name: Literal["sgd", "adamw"] = "sgd"
    lr: float = 0.01
    momentum: float = 0.9
    weight_decay: float = 4e-5

    def __post_init__(self):
        if not (0 < self.lr <= MAX_LR):
            raise ValueError(f"lr must be in (0, {MAX_LR}], got {self.lr}")
        if not 0 <= self.momentum < 1:
            raise ValueError(f"momentum must be in [0, 1), got {self.momentum}")
        if not 0 <= self.weight_decay <= 1:
            raise ValueError(f"weight_decay must be in [0, 1], got {self.weight_decay}")


@dataclass(frozen=True)
class ScheduleConfig:
    """Linear warm-up over ``warmup_iters`` steps from ``warmup_factor * lr`` to ``lr``, then
    cosine decay to ``min_lr_factor * lr`` at the last step, or step decay by ``gamma`` at
    each epoch in ``milestones``."""

    kind: Literal["cosine", "step"] = "cosine"
    warmup_iters: int = 100
    warmup_factor: float = 0.001
    min_lr_factor: float = 0.01
    milestones: tuple[int, ...] = ()
    gamma: float = 0.1

    def __post_init__(self):
        _in_range("warmup_iters", self.warmup_iters, 0, MAX_STEPS)
        if not 0 < self.warmup_factor <= 1:
            raise ValueError(f"warmup_factor must be in (0, 1], got {self.warmup_factor}")
        if not 0 <= self.min_lr_factor <= 1:
            raise ValueError(f"min_lr_factor must be in [0, 1], got {self.min_lr_factor}")
        if not (self.gamma > 0 and math.isfinite(self.gamma)):
            raise ValueError(f"gamma must be a finite number > 0, got {self.gamma}")
        if any(not 0 <= m <= RANGES["epochs"][1] for m in self.milestones):
            raise ValueError(
                f"milestones must be epochs in [0, {RANGES['epochs'][1]}], "
                f"got {list(self.milestones)}"
            )


@dataclass(frozen=True)
class EmaConfig:
    """An exponential moving average of the weights (:mod:`detservo.training.ema`):
    decay ``d`` ramped in over ``ramp_steps`` optimiser steps."""

    decay: float = 0.999
    ramp_steps: int = 200

    def __post_init__(self):
        if not 0 < self.decay < 1:
            raise ValueError(f"ema decay must be in (0, 1), got {self.decay}")
        _in_range("ema ramp_steps", self.ramp_steps, 1, MAX_STEPS)


@dataclass(frozen=True)
class MosaicConfig:
    """Mosaic in the online augmentation (:mod:`detservo.augment.mosaic`): the probability
    ``p`` that a training image becomes a mosaic of four, off for the last ``off_epochs``
    epochs; ``min_visibility``: the fraction of a box the seam must leave for it to stay."""

    p: float = 0.5
    off_epochs: int = 1
    min_visibility: float = 0.3

    def __post_init__(self):
        if not 0 <= self.p <= 1:
            raise ValueError(f"mosaic p must be in [0, 1], got {self.p}")
        if not 0 < self.min_visibility <= 1:
            raise ValueError(f"mosaic min_visibility must be in (0, 1], got {self.min_visibility}")
        _in_range("mosaic off_epochs", self.off_epochs, 0, RANGES["epochs"][1])


@dataclass(frozen=True)
class TrainRecipe:
    """Everything one training run needs besides the data (see training/README.md)."""

    model: str
    weights: str = "coco"  # coco | none | a checkpoint or state dict | an ssd-raw .onnx export
    train: TrainMode = "all"
    other_classes: Literal["refuse", "new_head"] = (
        "refuse"  # weights of other classes than the data's: refused, or a new class head
    )
    input_size: int = 320  # SSD: the fixed input's height; R-CNN family: the shorter side
    input_width: int | None = None  # SSDlite only: the input's width (None: input_size)
    letterbox: bool = False  # SSD only: pad frames of another aspect with grey, not stretch
    multi_scale: tuple[int, int] | None = (
        None  # not SSD: each step's shorter side drawn from low, low + 32, ..., high
    )
    anchor_scales: tuple[float, float] | None = None  # SSD only: default-box scale range
    iou_loss: Literal["none", "giou", "diou", "ciou"] = (
        "none"  # SSD only: an IoU box loss beside smooth L1
    )
    ema: EmaConfig | None = None  # validate, keep and export a moving average of the weights
    roi_samples: int | None = None  # R-CNN only: proposals per training image for the box head
    proposals: int | None = None  # R-CNN only: RPN proposals per image at inference (1000)
    epochs: int = 10
    batch_size: int = 8
    optimizer: OptimizerConfig = field(default_factory=OptimizerConfig)
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    augment: str | None = None  # an augmentation recipe (training/augment-*.yaml) or none
    mosaic: MosaicConfig | None = None  # four frames into one, after the augmentation
    patience: int = 10  # validations without a better val mAP@0.5 before stopping
    val_every: int = 1  # validate every N epochs (and after the last)
    bn_batches: int = (
        16  # training batches that re-estimate BatchNorm statistics before validating (0: off)
    )
    batchnorm: Literal["train", "frozen"] = (
        "train"  # frozen: every BatchNorm keeps its running statistics (affine still trained)
    )
    precision: Literal["fp32", "bf16", "auto"] = (
        "auto"  # auto: bf16 autocast on CPU with AMX, AMP on CUDA
    )
    channels_last: bool = True
    workers: int = 2
    seed: int = 0
    val_score_threshold: float = (
        0.001  # the model's score floor when validating (mAP needs low scores)
    )
    max_detections: int = 100  # per image, as COCO evaluation caps
    sample_images: int = 8

    def __post_init__(self):
        for name, (low, high) in RANGES.items():
            value = getattr(self, name)
            if value is not None:
                _in_range(name, value, low, high)
        if not 0 <= self.val_score_threshold <= 1:
            raise ValueError(
                f"val_score_threshold must be in [0, 1], got {self.val_score_threshold}"
            )
        self._check_model_keys()

    def _check_model_keys(self) -> None:
        """The model is one detservo builds; the SSD-only keys are set for SSD models only,
        within their ranges."""
        from detservo.training.registry import MIN_SSDLITE_INPUT, available_models

        known = available_models()
        if self.model not in known:
            raise ValueError(
                f"model '{self.model}' is not a detection model detservo builds "
                f"(torchvision detection models: {', '.join(known)})"
            )
        ssdlite = self.model.startswith("ssdlite320")
        if self.letterbox and not self.model.startswith("ssd"):
            raise ValueError(
                f"letterbox applies to SSD models only, not {self.model} (its resize keeps "
                "the frame's aspect already)"
            )
        if self.multi_scale is not None:
            self._check_multi_scale()
        if self.input_width is not None and not ssdlite:
            raise ValueError(f"input_width applies to SSDlite models only, not {self.model}")
        if ssdlite:
            for name in ("input_size", "input_width"):
                value = getattr(self, name)
                if value is not None and value < MIN_SSDLITE_INPUT:
                    raise ValueError(
                        f"{name} must be >= {MIN_SSDLITE_INPUT} for {self.model}, got {value}"
                    )
        if self.anchor_scales is not None:
            if not self.model.startswith("ssd"):
                raise ValueError(f"anchor_scales applies to SSD models only, not {self.model}")
            low, high = self.anchor_scales
            if not 0 < low < high <= 1:
                raise ValueError(
                    f"anchor_scales must satisfy 0 < min < max <= 1, got {[low, high]}"
                )

    def _check_multi_scale(self) -> None:
        """``multi_scale: [low, high]`` (:mod:`detservo.training.multi_scale`): a model that
        resizes to a shorter side, low <= input_size <= high, high - low a multiple of 32."""
        from detservo.training.multi_scale import STEP

        if self.model.startswith("ssd"):
            raise ValueError(
                f"multi_scale applies to models that resize to a shorter side, not {self.model} "
                "(its input is fixed)"
            )
        low, high = self.multi_scale
        _in_range("multi_scale low", low, STEP, RANGES["input_size"][1])
        _in_range("multi_scale high", high, STEP, RANGES["input_size"][1])
        if not low <= self.input_size <= high:
            raise ValueError(f"multi_scale {[low, high]} must contain input_size {self.input_size}")
        if (high - low) % STEP:
            raise ValueError(f"multi_scale {[low, high]}: high - low must be a multiple of {STEP}")

    def replace(self, **changes: Any) -> TrainRecipe:
        """A copy with the given (not None) values; a value out of range is a ConfigError
        naming the key."""
        try:
            return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})
        except (ValueError, TypeError) as exc:
            raise ConfigError(str(exc)) from None


class RecipeLoader(SafeLoader):
    """:class:`detservo.config.SafeLoader` that reads ``3e-3`` (exponent, no dot) as a float."""


RecipeLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def read_recipe_yaml(path: str | Path) -> Any:
    """A recipe file's contents: :func:`detservo.config.read_yaml` (its one-line errors for
    a missing, unreadable or malformed file), then the same text through
    :class:`RecipeLoader`, which differs only in reading ``3e-3`` as a float."""
    read_yaml(path)
    return yaml.load(Path(path).read_text(encoding="utf-8"), Loader=RecipeLoader)


def load_recipe(path: str | Path | dict | None = None) -> TrainRecipe:
    """Load a recipe (None: :data:`DEFAULT_RECIPE`). A relative ``augment`` path is taken
    relative to the recipe's folder (else to the working folder) and kept as an absolute
    path, so that the run's saved recipe names the same file from any working folder."""
    if path is None:
        path = DEFAULT_RECIPE
    if isinstance(path, dict):
        return from_dict(TrainRecipe, path, where="<dict>")
    recipe = from_dict(TrainRecipe, read_recipe_yaml(path) or {}, where=str(path))
    if recipe.augment and not Path(recipe.augment).is_absolute():
        beside = Path(path).parent / recipe.augment
        if beside.exists():
            recipe = dataclasses.replace(recipe, augment=str(beside.resolve()))
        elif Path(recipe.augment).exists():
            recipe = dataclasses.replace(recipe, augment=str(Path(recipe.augment).resolve()))
        else:
            raise ConfigError(
                f"augment: {recipe.augment} is neither beside the recipe ({beside}) nor "
                "relative to the working folder",
                where=path,
            )
    return recipe


def augment_digest(path: str | Path | None) -> str | None:
    """SHA-256 of an augmentation recipe's parsed content (its values as canonical JSON:
    comments and layout do not count), None for no augmentation. Two files that give the
    same augmentation have the same digest, wherever they lie."""
    if path is None:
        return None
    from detservo.augment.recipe import load_recipe as load_augment_recipe

    values = to_dict(load_augment_recipe(path))
    blob = json.dumps(values, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()
