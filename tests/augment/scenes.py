"""Test images whose ground truth is in the pixels: each object is a filled rectangle
of a colour no other pixel has, so its box in any output image is the extent of its
colour there (nearest-palette classification, robust to interpolated edges)."""

from __future__ import annotations

import numpy as np

BACKGROUND = (128, 128, 128)
PALETTE = [
    (255, 0, 0),
    (0, 255, 0),
    (0, 0, 255),
    (255, 255, 0),
    (0, 255, 255),
    (255, 0, 255),
    (255, 255, 255),
]


def rectangles_scene(
    height: int,
    width: int,
    n: int,
    rng: np.random.Generator,
    min_size: int = 60,
    max_size: int = 140,
    gap: int = 12,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """An image with ``n`` non-overlapping filled rectangles (colour k = PALETTE[k]) on grey.

    Returns (image HxWx3 uint8, boxes (n, 4) xyxy pixels with integer edges, labels 0..n-1).
    """
    image = np.empty((height, width, 3), np.uint8)
    image[:] = BACKGROUND
    boxes: list[list[int]] = []
    for _ in range(10_000):
        if len(boxes) == n:
            break
        w, h = (int(v) for v in rng.integers(min_size, max_size + 1, size=2))
        x0 = int(rng.integers(0, width - w + 1))
        y0 = int(rng.integers(0, height - h + 1))
        cand = [x0, y0, x0 + w, y0 + h]
        if all(
            cand[0] >= b[2] + gap
            or cand[2] + gap <= b[0]
            or cand[1] >= b[3] + gap
            or cand[3] + gap <= b[1]
            for b in boxes
        ):
            boxes.append(cand)
    assert len(boxes) == n, "could not place the rectangles"
    for k, (x0, y0, x1, y1) in enumerate(boxes):
        image[y0:y1, x0:x1] = PALETTE[k]
    return image, np.array(boxes, dtype=np.float64), np.arange(n, dtype=np.int64)


def classify(image: np.ndarray, extra_colours=()) -> np.ndarray:
    """Index of the nearest palette colour per pixel (-1 for background or an extra colour)."""
    colours = [*PALETTE, BACKGROUND, *extra_colours]
    pixels = image.astype(np.int32)
    best = np.full(image.shape[:2], np.iinfo(np.int32).max, dtype=np.int32)
    idx = np.zeros(image.shape[:2], dtype=np.int64)
    for k, colour in enumerate(colours):
        d = ((pixels - np.array(colour, dtype=np.int32)) ** 2).sum(-1)
        nearer = d < best
        best[nearer] = d[nearer]
        idx[nearer] = k
    return np.where(idx < len(PALETTE), idx, -1)


def colour_extent(classes: np.ndarray, k: int) -> np.ndarray | None:
    """xyxy extent (pixel edges) of the pixels of class ``k``, None if there are none."""
    ys, xs = np.nonzero(classes == k)
    if len(xs) == 0:
        return None
    return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], dtype=np.float64)


def iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0
