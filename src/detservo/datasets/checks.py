"""Checks shared by import and validate: one image file, one box, one COCO file's shape.

Image check: the file exists, its header size is within the pixel limit, it is
complete and decodes; its content hash (BLAKE2b-128 of the bytes) finds
duplicates. Box check: finite numbers, positive width and height, inside the image
up to ``CLIP_TOLERANCE_PX`` (a box that pokes out by less is clipped with a
warning; by more, an error). Structure check (:func:`check_coco_structure`): what a
split's annotation file must hold before its records can be indexed at all.
"""

from __future__ import annotations

import hashlib
import math
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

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


def is_number(value: object) -> bool:
    """True for an int or a float; False for a bool (JSON's ``true`` is not a number)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def is_int(value: object) -> bool:
    """True for an int that is not a bool (an id or a count as JSON or YAML gives it)."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_four_numbers(value: object) -> bool:
    """True for a list of exactly 4 ints/floats, no bools (a bbox field as JSON gives it)."""
    return isinstance(value, list) and len(value) == 4 and all(is_number(v) for v in value)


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


def link_outside(root: Path, rel: str, root_name: str) -> str | None:
    """Why ``root / rel`` leaves ``root`` (a resolved folder) once symbolic links are
    followed, as "is a link to X, outside <root_name>"; None when it stays inside."""
    try:
        target = (root / rel).resolve()
    except (OSError, RuntimeError, ValueError) as exc:  # a link loop, a NUL byte
        return f"cannot be resolved ({exc})"
    if target.is_relative_to(root):
        return None
    return f"is a link to {target}, outside {root_name}"


def check_coco_structure(data: Any, path: str | os.PathLike) -> None:
    """Raise DetservoError unless ``data`` is a COCO object whose records can be indexed.

    That is: an object with ``images``, ``annotations`` and ``categories`` lists (and
    an object as ``info``, if there is one); every
    image an object with an integer ``id``; every annotation an object with integer
    ``id`` and ``image_id``; every category an object. The error names the record.
    """
    if not isinstance(data, dict):
        raise DetservoError(
            f"expected a JSON object (COCO instances), got a {type(data).__name__}", where=path
        )
    for key in ("images", "annotations", "categories"):
        if not isinstance(data.get(key), list):
            raise DetservoError(f"COCO file has no '{key}' list", where=path)
    if not isinstance(data.get("info", {}), dict):
        raise DetservoError(f"'info' must be an object, got {data['info']!r}"[:200], where=path)
    required = {"images": ("id",), "annotations": ("id", "image_id"), "categories": ()}
    for key, fields in required.items():
        for k, record in enumerate(data[key]):
            where = f"{path}: {key}[{k}]"
            if not isinstance(record, dict):
                raise DetservoError(
                    f"record must be an object, got {type(record).__name__} {record!r}"[:200],
                    where=where,
                )
            for name in fields:
                if name not in record:
                    raise DetservoError(f"record has no '{name}'", where=where)
                if not is_int(record[name]):
                    raise DetservoError(
                        f"'{name}' must be an integer, got {record[name]!r}"[:200], where=where
                    )
