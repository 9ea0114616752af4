"""CutMix for detection (after Yun et al., ICCV 2019) as an albumentations transform.

A rectangle of the image is replaced by a rectangle cut from another, unlabelled
image: one drawn at random from a folder (the paper used random COCO images) or,
with no folder, a generated texture. For a W x H image:

- area fraction: lambda ~ Beta(a, b) (default Beta(1, 1), i.e. uniform), clipped to
  [lambda_min, lambda_max];
- size: w = round(W sqrt(lambda)), h = round(H sqrt(lambda)) pixels (the image's
  aspect ratio), at least 1;
- place: top-left corner uniform over the positions that keep it inside the image;
  with ``avoid_boxes`` only positions whose rectangle overlaps no box are used
  (tried ``placement_tries`` times, then lambda is halved; if nothing fits, the
  image is left as it is);
- content: the source image resized to W x H, from which a w x h rectangle at a
  uniformly drawn position is cut.

Boxes: the visible part of box B under patch P is B minus P. Its visible fraction
is f = 1 - |B n P| / |B|; a box with f = 0 (fully covered) or f < ``min_visibility``
is dropped, the others shrink to the bounding box of B minus P (which is smaller
than B only when P spans B completely along one axis).
"""

from __future__ import annotations

import os
from collections import OrderedDict
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from albumentations.core.bbox_utils import denormalize_bboxes, normalize_bboxes
from albumentations.core.transforms_interface import DualTransform
from albumentations.core.type_definitions import Targets

from detservo.datasets.boxes import area
from detservo.datasets.imageio import IMAGE_SUFFIXES, image_files, read_rgb
from detservo.errors import DetservoError


def visible_part(boxes: np.ndarray, rect: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Visible fraction f and bounding box of the visible part of each box under ``rect``.

    ``boxes`` (N, 4) and ``rect`` (4,) are xyxy pixels. Returns (f (N,), boxes (N, 4)):
    f = 1 - |B n P| / |B|; the bounding box of B minus P equals B unless P covers B's
    whole extent along x (then the y extent loses the covered end) or along y.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    px0, py0, px1, py1 = (float(v) for v in rect)
    x0, y0, x1, y1 = boxes.T
    iw = np.clip(np.minimum(x1, px1) - np.maximum(x0, px0), 0, None)
    ih = np.clip(np.minimum(y1, py1) - np.maximum(y0, py0), 0, None)
    a = area(boxes)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.where(a > 0, 1.0 - iw * ih / a, 0.0)
    out = boxes.copy()
    spans_x = (px0 <= x0) & (px1 >= x1)  # patch covers the box's full width
    spans_y = (py0 <= y0) & (py1 >= y1)
    overlap = (iw > 0) & (ih > 0)
    # Full width covered: the visible part is above and/or below the patch.
    cut_y = spans_x & overlap & ~spans_y
    top_covered = cut_y & (py0 <= y0)  # patch covers the top: visible part starts at py1
    bottom_covered = cut_y & (py1 >= y1)
    out[top_covered, 1] = py1
    out[bottom_covered, 3] = py0
    cut_x = spans_y & overlap & ~spans_x
    left_covered = cut_x & (px0 <= x0)
    right_covered = cut_x & (px1 >= x1)
    out[left_covered, 0] = px1
    out[right_covered, 2] = px0
    return frac, out


def generated_texture(height: int, width: int, rng: np.random.Generator) -> np.ndarray:
    """A random RGB texture: a smooth colour field (a coarse random grid of 2-8 cells per
    axis, bicubically upsampled) plus per-pixel Gaussian noise (sigma 4-20 grey levels)."""
    gh, gw = (int(v) for v in rng.integers(2, 9, size=2))
    coarse = rng.integers(0, 256, size=(gh, gw, 3)).astype(np.float32)
    field = cv2.resize(coarse, (width, height), interpolation=cv2.INTER_CUBIC)
    sigma = np.float32(rng.uniform(4, 20))
    noise = rng.standard_normal((height, width, 1), dtype=np.float32) * sigma
    return np.clip(field + noise, 0, 255).astype(np.uint8)


class ImageFolder:
    """The images of a folder (sorted, recursive), decoded lazily into an LRU cache
    of at most ``cache_size`` images."""

    def __init__(self, folder: str | os.PathLike, cache_size: int = 64):
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise DetservoError("CutMix image folder not found", where=self.folder)
        if cache_size < 1:
            raise ValueError(f"cache_size must be >= 1, got {cache_size}")
        self.paths = image_files(self.folder)
        if not self.paths:
            raise DetservoError(
                f"no images ({', '.join(IMAGE_SUFFIXES)}) in the CutMix folder", where=self.folder
            )
        self.cache_size = int(cache_size)
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()

    def __len__(self) -> int:
        return len(self.paths)

    def get(self, index: int) -> np.ndarray:
        """The index-th image as HxWx3 uint8 RGB (from the cache when present)."""
        if index in self._cache:
            self._cache.move_to_end(index)
            return self._cache[index]
        image = read_rgb(self.paths[index])
        self._cache[index] = image
        if len(self._cache) > self.cache_size:
            self._cache.popitem(last=False)
        return image

    def __getstate__(self):  # workers start with an empty cache
        state = self.__dict__.copy()
        state["_cache"] = OrderedDict()
        return state


class CutMix(DualTransform):
    """Paste a rectangle from an unlabelled image (module doc for the maths and box rule).

    Args:
        folder: folder of unlabelled images, or None for generated textures.
        area_range: (lambda_min, lambda_max), the clip range of the area fraction.
        beta: (a, b) of the Beta distribution of lambda.
        min_visibility: v in (0, 1]: boxes less than v visible are dropped.
        avoid_boxes: place the patch only where it covers no box.
        placement_tries: positions tried per size in ``avoid_boxes`` mode.
        cache_size: decoded folder images kept in memory.
        p: probability of applying the transform.
    """

    _targets = (Targets.IMAGE, Targets.MASK, Targets.BBOXES)

    def __init__(
        self,
        folder: str | os.PathLike | None = None,
        area_range: tuple[float, float] = (0.05, 0.4),
        beta: tuple[float, float] = (1.0, 1.0),
        min_visibility: float = 0.3,
        avoid_boxes: bool = False,
        placement_tries: int = 20,
        cache_size: int = 64,
        p: float = 0.5,
    ):
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"CutMix: p must be in [0, 1], got {p}")
        super().__init__(p=p)
        lo, hi = (float(v) for v in area_range)
        if not 0.0 < lo <= hi <= 1.0:
            raise ValueError(
                f"CutMix: area_range must satisfy 0 < low <= high <= 1, got {list(area_range)}"
            )
        a, b = (float(v) for v in beta)
        if not (a > 0 and b > 0):
            raise ValueError(f"CutMix: beta parameters must be > 0, got {list(beta)}")
        if not 0.0 < min_visibility <= 1.0:
            raise ValueError(f"CutMix: min_visibility must be in (0, 1], got {min_visibility}")
        if placement_tries < 1:
            raise ValueError(f"CutMix: placement_tries must be >= 1, got {placement_tries}")
        self.folder = None if folder is None else str(folder)
        self.images = None if folder is None else ImageFolder(folder, cache_size)
        self.area_range = (lo, hi)
        self.beta = (a, b)
        self.min_visibility = float(min_visibility)
        self.avoid_boxes = bool(avoid_boxes)
        self.placement_tries = int(placement_tries)
        self.cache_size = int(cache_size)

    def get_transform_init_args_names(self) -> tuple[str, ...]:
        return (
            "folder",
            "area_range",
            "beta",
            "min_visibility",
            "avoid_boxes",
            "placement_tries",
            "cache_size",
        )

    # -- parameters ---------------------------------------------------------------------

    def _draw_fraction(self) -> float:
        lo, hi = self.area_range
        return float(np.clip(self.random_generator.beta(*self.beta), lo, hi))

    def _place(
        self, width: int, height: int, fraction: float, boxes: np.ndarray
    ) -> np.ndarray | None:
        rng = self.random_generator
        scale = np.sqrt(fraction)
        w = max(1, round(width * scale))
        h = max(1, round(height * scale))
        if not self.avoid_boxes or len(boxes) == 0:
            x0 = int(rng.integers(0, width - w + 1))
            y0 = int(rng.integers(0, height - h + 1))
            return np.array([x0, y0, x0 + w, y0 + h])
        for _ in range(self.placement_tries):
            x0 = int(rng.integers(0, width - w + 1))
            y0 = int(rng.integers(0, height - h + 1))
            rect = np.array([x0, y0, x0 + w, y0 + h])
            frac, _ = visible_part(boxes, rect)
            if np.all(frac >= 1.0 - 1e-12):
                return rect
        return None

    def _source_patch(self, width: int, height: int, rect: np.ndarray) -> tuple[np.ndarray, int]:
        rng = self.random_generator
        w, h = int(rect[2] - rect[0]), int(rect[3] - rect[1])
        if self.images is None:
            return generated_texture(h, w, rng), -1
        index = int(rng.integers(0, len(self.images)))
        source = self.images.get(index)
        if source.shape[:2] != (height, width):
            source = cv2.resize(source, (width, height), interpolation=cv2.INTER_LINEAR)
        sx = int(rng.integers(0, width - w + 1))
        sy = int(rng.integers(0, height - h + 1))
        return np.ascontiguousarray(source[sy : sy + h, sx : sx + w]), index

    def get_params_dependent_on_data(
        self, params: dict[str, Any], data: dict[str, Any]
    ) -> dict[str, Any]:
        height, width = params["shape"][:2]
        boxes = np.zeros((0, 4))
        bboxes = data.get("bboxes")
        if bboxes is not None and len(bboxes):
            boxes = denormalize_bboxes(np.asarray(bboxes), (height, width))[:, :4].astype(
                np.float64
            )
        fraction = self._draw_fraction()
        rect = None
        for _ in range(8):
            rect = self._place(width, height, fraction, boxes)
            if rect is not None or not self.avoid_boxes:
                break
            fraction /= 2.0
        if rect is None:
            return {"rect": None, "patch": None, "source_index": -2, "fraction": 0.0}
        patch, index = self._source_patch(width, height, rect)
        return {"rect": rect, "patch": patch, "source_index": index, "fraction": fraction}

    # -- targets -------------------------------------------------------------------------

    def apply(self, img: np.ndarray, rect, patch, **params: Any) -> np.ndarray:
        if rect is None:
            return img
        out = img.copy()
        x0, y0, x1, y1 = (int(v) for v in rect)
        if img.dtype == np.uint8:
            out[y0:y1, x0:x1] = patch
        else:
            out[y0:y1, x0:x1] = (patch / 255.0).astype(img.dtype)
        return out

    def apply_to_mask(self, mask: np.ndarray, **params: Any) -> np.ndarray:
        return mask

    def apply_to_bboxes(self, bboxes: np.ndarray, rect, **params: Any) -> np.ndarray:
        if rect is None or len(bboxes) == 0:
            return bboxes
        shape = params["shape"][:2]
        pixels = denormalize_bboxes(bboxes, shape)
        frac, visible = visible_part(pixels[:, :4].astype(np.float64), rect)
        keep = (frac > 1e-12) & (frac >= self.min_visibility - 1e-9)
        pixels = pixels.copy()
        pixels[:, :4] = visible
        return normalize_bboxes(pixels[keep], shape)
