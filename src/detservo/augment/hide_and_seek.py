"""Hide-and-Seek (Singh and Lee, ICCV 2017) as an albumentations transform.

The image is divided into a grid; each cell is hidden (filled with a constant
colour, normally the dataset's mean) independently with probability ``q``. The
cell size s is drawn per image, uniformly from a set given at a reference image
size R (the original method: s in {0, 16, 32, 44, 56} at R = 224); s = 0 means
nothing is hidden. The grid scales with the image on each axis, so a W x H
image has cells of

    c_x = s * W / R,   c_y = s * H / R   (pixels),

which are square once the image is resized to the detector's square input.
Cell j along x spans pixel columns [round(j c_x), round((j + 1) c_x)) clipped to W
(the last cell may be partial); likewise along y.

Boxes are unchanged by default (the object is still there, only partly hidden).
With ``min_visibility`` v set, a box is kept only if its visible fraction

    f = 1 - |box n hidden| / |box|

is at least v (areas in pixels^2, computed exactly from the hidden rectangles).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from albumentations.core.bbox_utils import denormalize_bboxes
from albumentations.core.transforms_interface import DualTransform
from albumentations.core.type_definitions import Targets

from detservo.datasets.boxes import area


def grid_edges(length: int, cell: float) -> np.ndarray:
    """Pixel edges 0 = e_0 < e_1 < ... < e_n = length of cells ``cell`` pixels wide."""
    if cell <= 0:
        return np.array([0, length], dtype=np.int64)
    n = int(np.ceil(length / cell - 1e-9))
    edges = np.round(np.arange(n + 1) * cell).astype(np.int64)
    edges[-1] = length
    return np.unique(np.clip(edges, 0, length))


def hidden_rectangles(x_edges: np.ndarray, y_edges: np.ndarray, hidden: np.ndarray) -> np.ndarray:
    """The hidden cells as (K, 4) int xyxy pixel rectangles; ``hidden`` is (rows, cols) bool."""
    rows, cols = np.nonzero(hidden)
    return (
        np.stack([x_edges[cols], y_edges[rows], x_edges[cols + 1], y_edges[rows + 1]], axis=1)
        .astype(np.int64)
        .reshape(-1, 4)
    )


def covered_area(boxes: np.ndarray, rects: np.ndarray) -> np.ndarray:
    """Area (px^2) of each box covered by the union of disjoint rectangles ``rects``."""
    if len(boxes) == 0 or len(rects) == 0:
        return np.zeros(len(boxes))
    lt = np.maximum(boxes[:, None, :2], rects[None, :, :2])
    rb = np.minimum(boxes[:, None, 2:4], rects[None, :, 2:4])
    wh = np.clip(rb - lt, 0, None)
    return (wh[..., 0] * wh[..., 1]).sum(axis=1)


def visible_fraction(boxes: np.ndarray, rects: np.ndarray) -> np.ndarray:
    """f = 1 - covered / area for each box (0 for a degenerate box)."""
    a = area(boxes)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(a > 0, 1.0 - covered_area(boxes, rects) / a, 0.0)


class HideAndSeek(DualTransform):
    """Hide grid cells of the image (module doc for the maths).

    Args:
        cell_sizes: the cell sizes s to draw from (pixels at ``reference_size``; 0 = no hiding).
        reference_size: R, the image size at which ``cell_sizes`` are given.
        hide_prob: q, the probability that a cell is hidden.
        fill: RGB colour of hidden pixels (0-255).
        min_visibility: None keeps every box; v in (0, 1] drops boxes less than v visible.
        p: probability of applying the transform.
    """

    _targets = (Targets.IMAGE, Targets.MASK, Targets.BBOXES)

    def __init__(
        self,
        cell_sizes: Sequence[int] = (0, 16, 32, 44, 56),
        reference_size: int = 224,
        hide_prob: float = 0.5,
        fill: Sequence[float] = (124, 116, 104),
        min_visibility: float | None = None,
        p: float = 1.0,
    ):
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"HideAndSeek: p must be in [0, 1], got {p}")
        super().__init__(p=p)
        sizes = tuple(int(s) for s in cell_sizes)
        if not sizes or any(s < 0 for s in sizes):
            raise ValueError(
                f"HideAndSeek: cell_sizes must be non-empty and >= 0, got {list(cell_sizes)}"
            )
        if reference_size <= 0:
            raise ValueError(f"HideAndSeek: reference_size must be > 0, got {reference_size}")
        if not 0.0 <= hide_prob <= 1.0:
            raise ValueError(f"HideAndSeek: hide_prob must be in [0, 1], got {hide_prob}")
        colour = tuple(float(v) for v in fill)
        if len(colour) != 3 or not all(0 <= v <= 255 for v in colour):
            raise ValueError(f"HideAndSeek: fill must be 3 values in [0, 255], got {list(fill)}")
        if min_visibility is not None and not 0.0 < min_visibility <= 1.0:
            raise ValueError(
                f"HideAndSeek: min_visibility must be in (0, 1] or None, got {min_visibility}"
            )
        self.cell_sizes = sizes
        self.reference_size = int(reference_size)
        self.hide_prob = float(hide_prob)
        self.fill = colour
        self.min_visibility = min_visibility

    def get_transform_init_args_names(self) -> tuple[str, ...]:
        return ("cell_sizes", "reference_size", "hide_prob", "fill", "min_visibility")

    def get_params_dependent_on_data(
        self, params: dict[str, Any], data: dict[str, Any]
    ) -> dict[str, Any]:
        height, width = params["shape"][:2]
        size = self.cell_sizes[self.py_random.randrange(len(self.cell_sizes))]
        if size == 0:
            x_edges = np.array([0, width])
            y_edges = np.array([0, height])
            hidden = np.zeros((1, 1), dtype=bool)
        else:
            x_edges = grid_edges(width, size * width / self.reference_size)
            y_edges = grid_edges(height, size * height / self.reference_size)
            hidden = (
                self.random_generator.random((len(y_edges) - 1, len(x_edges) - 1)) < self.hide_prob
            )
        return {
            "cell_size": size,
            "x_edges": x_edges,
            "y_edges": y_edges,
            "hidden": hidden,
            "holes": hidden_rectangles(x_edges, y_edges, hidden),
        }

    def apply(self, img: np.ndarray, holes: np.ndarray, **params: Any) -> np.ndarray:
        if len(holes) == 0:
            return img
        out = img.copy()
        fill = np.asarray(self.fill, dtype=np.float64)
        if img.ndim == 2 or img.shape[2] != 3:
            fill = fill.mean()
        value = (
            np.round(fill).astype(np.uint8)
            if img.dtype == np.uint8
            else (fill / 255.0).astype(img.dtype)
        )
        for x0, y0, x1, y1 in holes.tolist():  # slice writes: far faster than a boolean mask
            out[y0:y1, x0:x1] = value
        return out

    def apply_to_mask(self, mask: np.ndarray, **params: Any) -> np.ndarray:
        return mask

    def apply_to_bboxes(self, bboxes: np.ndarray, holes: np.ndarray, **params: Any) -> np.ndarray:
        if self.min_visibility is None or len(bboxes) == 0 or len(holes) == 0:
            return bboxes
        pixels = denormalize_bboxes(bboxes, params["shape"][:2])[:, :4].astype(np.float64)
        keep = visible_fraction(pixels, holes) >= self.min_visibility - 1e-9
        return bboxes[keep]
