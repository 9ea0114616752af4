"""Training recipes: strict YAML (``training/*.yaml``) -> :class:`TrainRecipe`.

Every key is checked (unknown keys are errors naming the key and the file), and
every number is checked against its range; the command line may override a few
(model, weights, train, epochs, batch size, precision, workers).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from detservo.config import load_config
from detservo.errors import ConfigError

TrainMode = Literal["head", "head+neck", "all"]


@dataclass(frozen=True)
class OptimizerConfig:
    """SGD (momentum, Nesterov off) or AdamW; ``lr`` is the peak learning rate after warm-up."""

    name: Literal["sgd", "adamw"] = "sgd"
    lr: float = 0.01
    momentum: float = 0.9
    weight_decay: float = 4e-5

    def __post_init__(self):
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"lr must be a finite number > 0, got {self.lr}")
        if not 0 <= self.momentum < 1:
            raise ValueError(f"momentum must be in [0, 1), got {self.momentum}")
        if not (self.weight_decay >= 0 and math.isfinite(self.weight_decay)):
            raise ValueError(f"weight_decay must be a finite number >= 0, got {self.weight_decay}")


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
        if self.warmup_iters < 0:
            raise ValueError(f"warmup_iters must be >= 0, got {self.warmup_iters}")
        if not 0 < self.warmup_factor <= 1:
            raise ValueError(f"warmup_factor must be in (0, 1], got {self.warmup_factor}")
        if not 0 <= self.min_lr_factor <= 1:
            raise ValueError(f"min_lr_factor must be in [0, 1], got {self.min_lr_factor}")
        if not (self.gamma > 0 and math.isfinite(self.gamma)):
            raise ValueError(f"gamma must be a finite number > 0, got {self.gamma}")
        if any(m < 0 for m in self.milestones):
            raise ValueError(f"milestones must be epochs >= 0, got {list(self.milestones)}")


@dataclass(frozen=True)
class EmaConfig:
    """An exponential moving average of the weights (:mod:`detservo.training.ema`):
    decay ``d`` ramped in over ``ramp_steps`` optimiser steps."""

    decay: float = 0.999
    ramp_steps: int = 200

    def __post_init__(self):
        if not 0 < self.decay < 1:
            raise ValueError(f"ema decay must be in (0, 1), got {self.decay}")
        if self.ramp_steps < 1:
            raise ValueError(f"ema ramp_steps must be >= 1, got {self.ramp_steps}")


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
        least = {
            "epochs": 1,
            "batch_size": 1,
            "input_size": 1,
            "input_width": 1,
            "patience": 1,
            "val_every": 1,
            "bn_batches": 0,
            "workers": 0,
            "max_detections": 1,
            "sample_images": 0,
            "roi_samples": 1,
            "proposals": 1,
        }
        for name, low in least.items():
            value = getattr(self, name)
            if value is not None and value < low:
                raise ValueError(f"{name} must be >= {low}, got {value}")
        if not 0 <= self.val_score_threshold <= 1:
            raise ValueError(
                f"val_score_threshold must be in [0, 1], got {self.val_score_threshold}"
            )

    def replace(self, **changes: Any) -> TrainRecipe:
        """A copy with the given (not None) values; a value out of range is a ConfigError
        naming the key."""
        try:
            return dataclasses.replace(self, **{k: v for k, v in changes.items() if v is not None})
        except (ValueError, TypeError) as exc:
            raise ConfigError(str(exc)) from None


def load_recipe(path: str | Path | dict) -> TrainRecipe:
    """Load a recipe; a relative ``augment`` path is taken relative to the recipe's folder."""
    recipe = load_config(TrainRecipe, path)
    if isinstance(path, (str, Path)) and recipe.augment and not Path(recipe.augment).is_absolute():
        beside = Path(path).parent / recipe.augment
        if beside.exists():
            recipe = dataclasses.replace(recipe, augment=str(beside))
        elif not Path(recipe.augment).exists():
            raise ConfigError(
                f"augment: {recipe.augment} is neither beside the recipe ({beside}) nor "
                "relative to the working folder",
                where=path,
            )
    return recipe
