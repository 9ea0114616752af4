"""Checks shared by import and validate: one image file, one box.

Image check: the file exists, its header size is within the pixel limit, it is
complete and decodes; its content hash (BLAKE2b-128 of the bytes) finds
duplicates. Box check: finite numbers, positive width and height, inside the image
up to ``CLIP_TOLERANCE_PX`` (a box that pokes out by less is clipped with a
warning; by more, an error).
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np

from detservo.datasets.imageio import MAX_PIXELS, ImageInfo, decode_rgb, read_bytes
from detservo.errors import DetservoError

CLIP_TOLERANCE_PX = 1.0
"""How far (pixels) a box may extend past the image border and still be clipped."""

FLOAT_SLACK_PX = 1e-6
"""Overshoot this small is float round-off (normalised -> pixels), clipped without a warning."""

T = TypeVar("T")
R = TypeVar("R")


@dataclass(frozen=True)
class ImageCheck:
    path: Path
    info: ImageInfo | None
    digest: str | None
    problem: str | None  # one-line reason when the image is unusable


def check_image(path: str | os.PathLike, max_pixels: int = MAX_PIXELS) -> ImageCheck:
    """Read, hash and fully decode one image; never raises for a bad file."""
    path = Path(path)
    try:
        data = read_bytes(path)
        digest = hashlib.blake2b(data, digest_size=16).hexdigest()
        _, info = decode_rgb(data, path, max_pixels)
    except DetservoError as exc:
        return ImageCheck(path, None, None, exc.problem)
    return ImageCheck(path, info, digest, None)


def parallel_map(
    fn: Callable[[T], R], items: Iterable[T], workers: int | None = None
) -> Iterator[R]:
    """``map`` over a thread pool, in order. Decoding releases the GIL, so threads scale."""
    workers = workers or os.cpu_count() or 1
    if workers == 1:
        yield from map(fn, items)
        return
    with ThreadPoolExecutor(max_workers=workers) as pool:
        yield from pool.map(fn, items)


def is_four_numbers(value: object) -> bool:
    """True for a list of exactly 4 ints/floats (a bbox field as JSON gives it)."""
    return (
        isinstance(value, list)
        and len(value) == 4
        and all(isinstance(v, (int, float)) for v in value)
    )


@dataclass(frozen=True)
class BoxCheck:
    box: np.ndarray | None  # the (possibly clipped) xyxy box, None when unusable
    problem: str | None = None  # error message
    clipped_by: float = 0.0  # pixels clipped off (a warning when > 0)


def check_box(xyxy: Iterable[float], width: int, height: int) -> BoxCheck:
    """Check one pixel xyxy box against an image of ``width`` x ``height`` pixels."""
    x0, y0, x1, y1 = (float(v) for v in xyxy)
    if not all(math.isfinite(v) for v in (x0, y0, x1, y1)):
        return BoxCheck(None, "box has a non-finite coordinate")
    if x1 - x0 <= 0 or y1 - y0 <= 0:
        return BoxCheck(None, f"box has zero or negative size ({x1 - x0:.3g} x {y1 - y0:.3g} px)")
    over = max(-x0, -y0, x1 - width, y1 - height, 0.0)
    if over > CLIP_TOLERANCE_PX:
        return BoxCheck(
            None,
            f"box [{x0:.1f}, {y0:.1f}, {x1:.1f}, {y1:.1f}] extends {over:.1f} px past the "
            f"{width} x {height} image",
        )
    box = np.array([max(x0, 0.0), max(y0, 0.0), min(x1, width), min(y1, height)])
    if box[2] - box[0] <= 0 or box[3] - box[1] <= 0:
        return BoxCheck(None, "box lies outside the image")
    return BoxCheck(box, None, over if over > FLOAT_SLACK_PX else 0.0)
