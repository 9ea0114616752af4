"""Multi-scale training for the models that resize to a shorter side (anchor-free, FCOS,
R-CNN family): training step t resizes its batch to shorter side s_t, drawn uniformly
from S = {low, low + 32, ..., high} (recipe ``multi_scale: [low, high]``), with the
longer-side cap the model's builder sets for a shorter side of s_t
(:func:`detservo.training.registry.longer_side_cap`, round(4 s_t / 3)).
Validation, BatchNorm re-estimation and the export keep the recipe's ``input_size``.

s_t depends on (seed, t) alone, so a resumed run draws the sizes the uninterrupted one
would have drawn. A shorter side s scales a frame by s / min(h, w) for frames up to 4:3,
so an object of d px at ``input_size`` N is seen at d s / N: over 224 ... 352 at N = 288,
0.78 d to 1.22 d.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np
import torch

from detservo.training.registry import longer_side_cap

STEP = 32
"""Spacing of the drawn sizes: the coarsest stride, to which inputs are padded anyway."""


def scales(low: int, high: int) -> list[int]:
    """S of the module docstring."""
    return list(range(low, high + 1, STEP))


class MultiScale:
    """Sets ``model.transform``'s sizes to s_t for the length of one training forward."""

    def __init__(self, model: torch.nn.Module, low: int, high: int, seed: int):
        self.transform = model.transform
        self.sizes = scales(low, high)
        self.seed = seed

    def size_at(self, step: int) -> int:
        """s_t: the size step ``step`` trains at."""
        rng = np.random.default_rng([self.seed, step])
        return self.sizes[int(rng.integers(len(self.sizes)))]

    @contextlib.contextmanager
    def at(self, step: int) -> Iterator[int]:
        t = self.transform
        kept = (t.min_size, t.max_size)
        s = self.size_at(step)
        t.min_size, t.max_size = (s,), longer_side_cap(s)
        try:
            yield s
        finally:
            t.min_size, t.max_size = kept
