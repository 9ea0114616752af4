"""Feeding torchvision detectors: samples -> (CHW float image in [0, 1], target dict).

Targets follow torchvision's convention: ``boxes`` (N, 4) float32 xyxy pixels and
``labels`` (N,) int64 with the background at 0, so dataset class k becomes k + 1.
Resizing and normalisation happen inside the model (its ``transform``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.utils.data

from detservo.datasets.canonical import Split
from detservo.errors import DetservoError

MIN_IMAGE_SIDE = 32
"""Images smaller than this (pixels, either side) are refused: detectors downsample by 32."""


def to_tensor(image: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1).float().div_(255.0)


def to_target(boxes: np.ndarray, labels: np.ndarray) -> dict[str, torch.Tensor]:
    return {
        "boxes": torch.as_tensor(np.asarray(boxes, np.float32).reshape(-1, 4)),
        "labels": torch.as_tensor(np.asarray(labels, np.int64).reshape(-1) + 1),
    }


class DetectionDataset(torch.utils.data.Dataset):
    """A split (optionally through an augmentation recipe) as torchvision inputs."""

    def __init__(self, split: Split, augment: str | Path | None = None, seed: int = 0):
        self.split = split
        self.source = split
        if augment is not None:
            from detservo.augment import AugmentedSplit

            self.source = AugmentedSplit(split, augment, seed=seed)
        self.seed = seed

    def __len__(self) -> int:
        return len(self.split)

    def __getitem__(self, index: int):
        sample = self.source[index] if self.source is not self.split else self.split.sample(index)
        return (
            to_tensor(sample.image),
            to_target(sample.boxes, sample.labels),
            int(sample.record["id"]),
        )


def collate(batch):
    images, targets, ids = zip(*batch, strict=True)
    return list(images), list(targets), list(ids)


def check_split_for_training(split: Split, where) -> None:
    if len(split) == 0:
        raise DetservoError(f"split '{split.name}' has no images to train on", where=where)
    for rec in split.images:
        if min(rec["width"], rec["height"]) < MIN_IMAGE_SIDE:
            raise DetservoError(
                f"image {rec['file_name']} is {rec['width']} x {rec['height']}, smaller than the "
                f"{MIN_IMAGE_SIDE} px minimum side the detectors accept",
                where=where,
            )
