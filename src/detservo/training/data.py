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

from detservo.augment.mosaic import Tile, mosaic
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


def pass_seed(
    seed: int, epoch: int, kind: int, index: int | None = None, part: int | None = None
) -> int:
    """A 63-bit seed mixed from the run's ``seed``, the ``epoch``, the ``kind`` of pass over
    the data (:data:`TRAINING_PASS`, :data:`BATCHNORM_PASS`) and, for one image's
    augmentation, its ``index`` (and ``part``: the frames of a mosaic)
    (``numpy.random.SeedSequence``: distinct inputs give independent streams)."""
    entropy = [seed, epoch, kind] + ([] if index is None else [index])
    entropy += [] if part is None else [part]
    return int(np.random.SeedSequence(entropy).generate_state(2, np.uint64)[0] >> np.uint64(1))


TRAINING_PASS = 0
"""The ``kind`` of :func:`pass_seed` for an epoch's training batches."""
BATCHNORM_PASS = 1
"""The ``kind`` of :func:`pass_seed` for the batches that re-estimate BatchNorm statistics."""


class DetectionDataset(torch.utils.data.Dataset):
    """A split (optionally through an augmentation recipe) as torchvision inputs.

    With augmentation, image ``i`` of a pass is augmented from the stream
    ``pass_seed(seed, epoch, kind, i)`` (:meth:`set_pass` sets epoch and kind; the data
    loader's worker processes get them with their copy of the dataset, at each new
    iterator): what an image becomes depends on neither the worker that reads it nor on
    what the process drew before, so a resumed run replays an epoch exactly.

    With ``mosaic`` (its probability ``p``), a training pass of an epoch before the last
    ``off_epochs`` of ``epochs`` makes image ``i`` a mosaic (:mod:`detservo.augment.mosaic`)
    of itself and three images drawn from the split, each augmented from its own stream.
    Batches that re-estimate BatchNorm see no mosaic: they measure the statistics of the
    frames the model will run on.
    """

    def __init__(
        self,
        split: Split,
        augment: str | Path | None = None,
        seed: int = 0,
        mosaic=None,
        epochs: int = 1,
    ):
        self.split = split
        self.source = split
        if augment is not None:
            from detservo.augment import AugmentedSplit

            self.source = AugmentedSplit(split, augment, seed=seed)
        self.seed = seed
        self.mosaic, self.epochs = mosaic, epochs
        self.epoch, self.kind = 0, TRAINING_PASS

    def set_pass(self, epoch: int, kind: int) -> None:
        """The pass (0-based ``epoch``, ``kind``) the next iterator reads."""
        self.epoch, self.kind = epoch, kind

    def __len__(self) -> int:
        return len(self.split)

    def _sample(self, index: int, part: int | None = None):
        if self.source is self.split:
            return self.split.sample(index)
        self.source.reseed(pass_seed(self.seed, self.epoch, self.kind, index, part))
        return self.source[index]

    def _mosaic_now(self) -> bool:
        return (
            self.mosaic is not None
            and self.kind == TRAINING_PASS
            and self.epoch < self.epochs - self.mosaic.off_epochs
        )

    def __getitem__(self, index: int):
        sample = self._sample(index)
        image, boxes, labels = sample.image, sample.boxes, sample.labels
        if self._mosaic_now():
            rng = np.random.default_rng(pass_seed(self.seed, self.epoch, self.kind, index, 4))
            if rng.random() < self.mosaic.p:
                others = rng.integers(0, len(self), 3)
                tiles = [Tile(image, boxes, labels)] + [
                    Tile(s.image, s.boxes, s.labels)
                    for s in (self._sample(int(j), q) for q, j in enumerate(others))
                ]
                made = mosaic(tiles, rng, self.mosaic.min_visibility)
                image, boxes, labels = made.image, made.boxes, made.labels
        return (to_tensor(image), to_target(boxes, labels), int(sample.record["id"]))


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
