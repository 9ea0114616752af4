"""Rotation by quarter turns, with a cycling mode for offline expansion.

A rotation by k quarter turns (k * pi / 2, counter-clockwise as the image is
displayed) maps an H x W image to W x H when k is odd (``np.rot90``). In
normalised xyxy box coordinates (u = x / W, v = y / H) one quarter turn is

    (u0, v0, u1, v1) -> (v0, 1 - u1, v1, 1 - u0),

which is exact for boxes whose edges lie on pixel edges. The maths is
albumentations' own ``RandomRotate90`` (checked box-exact by the tests); this
class only adds the choice of turns and the cycling used by
``detservo data augment --copies K``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import albumentations as A
import cv2
import numpy as np

# cv2.rotate codes for k = 1, 2, 3 counter-clockwise quarter turns.
_CV2_ROTATION = {1: cv2.ROTATE_90_COUNTERCLOCKWISE, 2: cv2.ROTATE_180, 3: cv2.ROTATE_90_CLOCKWISE}


class QuarterTurn(A.RandomRotate90):
    """Rotate by k quarter turns, k uniform over ``quarter_turns``.

    Set :attr:`cycle_index` to an integer c to force k = ``quarter_turns[c % n]``
    (the offline expansion cycles c over the copies of an image); None draws k.
    """

    def __init__(self, quarter_turns: Sequence[int] = (0, 1, 2, 3), p: float = 1.0):
        turns = tuple(int(k) for k in quarter_turns)
        if not turns or any(k not in (0, 1, 2, 3) for k in turns):
            raise ValueError(
                f"quarter_turns must be a non-empty sequence of 0..3, got {list(quarter_turns)}"
            )
        super().__init__(p=p)
        self.quarter_turns = turns
        self.cycle_index: int | None = None

    def get_params(self) -> dict[str, Any]:
        if self.cycle_index is not None:
            return {"factor": self.quarter_turns[self.cycle_index % len(self.quarter_turns)]}
        return {"factor": self.quarter_turns[self.py_random.randrange(len(self.quarter_turns))]}

    def apply(self, img: np.ndarray, factor: int, **params: Any) -> np.ndarray:
        """``np.rot90(img, factor)``, through cv2.rotate (a contiguous result, ~10x faster
        than copying np.rot90's strided view) where OpenCV handles the array."""
        if factor == 0:
            return img
        if (
            img.dtype in (np.uint8, np.float32)
            and img.ndim in (2, 3)
            and (img.ndim == 2 or img.shape[2] <= 4)
        ):
            return cv2.rotate(img, _CV2_ROTATION[factor])
        return np.ascontiguousarray(np.rot90(img, factor))

    def should_apply(self, force_apply: bool = False) -> bool:
        # A cycled copy always gets its prescribed turn.
        return self.cycle_index is not None or super().should_apply(force_apply)
