"""Mosaic: four labelled frames tiled into one, at their own scale (after YOLOv4).

For a W x H canvas and a centre (x_c, y_c) drawn uniformly from
[W/4, 3W/4] x [H/4, 3H/4], the canvas splits into four regions

    R_0 = [0, x_c) x [0, y_c)      R_1 = [x_c, W) x [0, y_c)
    R_2 = [0, x_c) x [y_c, H)      R_3 = [x_c, W) x [y_c, H)

Region R_k (w_k x h_k) shows a w_k x h_k window of frame k at an offset (o_x, o_y)
drawn uniformly inside it (a frame of another size is first resized to W x H, its boxes
scaled alike). A box B of frame k moves by t = (R_k's corner - o) and is clipped to R_k;
it is kept when the clipped area is at least ``min_visibility`` of B's area, so a box the
seam cuts to a sliver is dropped rather than kept as a box around a fragment.

Objects keep their pixel size (no scale change), so what a frame teaches about small
objects stays; each training image holds the objects and backgrounds of four.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from detservo.datasets.boxes import area


@dataclass
class Tile:
    """One frame of a mosaic: RGB ``image`` (H, W, 3), ``boxes`` (N, 4) xyxy pixels, ``labels`` (N,)."""

    image: np.ndarray
    boxes: np.ndarray
    labels: np.ndarray


def regions(width: int, height: int, centre: tuple[int, int]) -> list[tuple[int, int, int, int]]:
    """(x0, y0, x1, y1) of the four regions around ``centre`` (module docstring)."""
    xc, yc = centre
    return [(0, 0, xc, yc), (xc, 0, width, yc), (0, yc, xc, height), (xc, yc, width, height)]


def _at_size(tile: Tile, width: int, height: int) -> Tile:
    h, w = tile.image.shape[:2]
    if (w, h) == (width, height):
        return tile
    scale = np.array([width / w, height / h, width / w, height / h])
    image = cv2.resize(tile.image, (width, height), interpolation=cv2.INTER_LINEAR)
    return Tile(image, np.asarray(tile.boxes, np.float64).reshape(-1, 4) * scale, tile.labels)


def mosaic(tiles: list[Tile], rng: np.random.Generator, min_visibility: float = 0.3) -> Tile:
    """Four ``tiles`` as one mosaic of the first tile's size (module docstring)."""
    if len(tiles) != 4:
        raise ValueError(f"a mosaic takes 4 frames, got {len(tiles)}")
    height, width = tiles[0].image.shape[:2]
    centre = (
        int(rng.integers(width // 4, 3 * width // 4 + 1)),
        int(rng.integers(height // 4, 3 * height // 4 + 1)),
    )
    canvas = np.zeros_like(tiles[0].image)
    all_boxes, all_labels = [], []
    for tile, (x0, y0, x1, y1) in zip(tiles, regions(width, height, centre), strict=True):
        tile = _at_size(tile, width, height)
        rw, rh = x1 - x0, y1 - y0
        if rw == 0 or rh == 0:
            continue
        ox = int(rng.integers(0, width - rw + 1))
        oy = int(rng.integers(0, height - rh + 1))
        canvas[y0:y1, x0:x1] = tile.image[oy : oy + rh, ox : ox + rw]
        boxes = np.asarray(tile.boxes, np.float64).reshape(-1, 4)
        moved = boxes + np.array([x0 - ox, y0 - oy, x0 - ox, y0 - oy], dtype=np.float64)
        clipped = np.clip(moved, [x0, y0, x0, y0], [x1, y1, x1, y1])
        whole, inside = area(moved), area(clipped)
        with np.errstate(divide="ignore", invalid="ignore"):
            kept = (inside > 0) & (np.where(whole > 0, inside / whole, 0.0) >= min_visibility)
        all_boxes.append(clipped[kept])
        all_labels.append(np.asarray(tile.labels, np.int64).reshape(-1)[kept])
    return Tile(
        canvas,
        np.concatenate(all_boxes).astype(np.float32).reshape(-1, 4),
        np.concatenate(all_labels),
    )
