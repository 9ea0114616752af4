"""Drawing boxes and tiling images (OpenCV; RGB arrays in and out)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

# Distinct colours (RGB), class i gets PALETTE[i % len]: blue, green, red first, as in the paper's figures.
PALETTE = [
    (40, 110, 255), (40, 200, 60), (235, 50, 50), (255, 190, 0), (170, 60, 230),
    (0, 200, 210), (255, 110, 180), (140, 90, 40), (120, 120, 120), (0, 0, 0),
]  # fmt: skip


def class_colour(label: int) -> tuple[int, int, int]:
    return PALETTE[int(label) % len(PALETTE)]


def draw_boxes(
    rgb: np.ndarray,
    boxes: np.ndarray,
    labels: Sequence[int],
    names: Sequence[str],
    scores: Sequence[float] | None = None,
    thickness: int = 2,
) -> np.ndarray:
    """A copy of ``rgb`` with each xyxy box outlined and captioned with its class (and score)."""
    out = np.ascontiguousarray(rgb).copy()
    scale = max(0.35, min(out.shape[:2]) / 900)
    for k, (box, label) in enumerate(zip(np.asarray(boxes).reshape(-1, 4), labels, strict=True)):
        colour = class_colour(label)
        x0, y0, x1, y1 = (round(float(v)) for v in box)
        cv2.rectangle(out, (x0, y0), (x1 - 1, y1 - 1), colour, thickness)
        text = names[label] if 0 <= label < len(names) else str(label)
        if scores is not None:
            text += f" {scores[k]:.2f}"
        (tw, th), base = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
        ty = y0 - 2 if y0 - th - base - 2 >= 0 else y0 + th + 2
        cv2.rectangle(out, (x0, ty - th - 2), (x0 + tw + 2, ty + base - 2), colour, -1)
        cv2.putText(
            out,
            text,
            (x0 + 1, ty - 2),
            cv2.FONT_HERSHEY_SIMPLEX,
            scale,
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )
    return out


def fit(rgb: np.ndarray, width: int, height: int) -> np.ndarray:
    """Scale ``rgb`` to fit in width x height, keeping its aspect, centred on grey."""
    h, w = rgb.shape[:2]
    s = min(width / w, height / h)
    nw, nh = max(1, round(w * s)), max(1, round(h * s))
    canvas = np.full((height, width, 3), 48, np.uint8)
    x, y = (width - nw) // 2, (height - nh) // 2
    canvas[y : y + nh, x : x + nw] = cv2.resize(rgb, (nw, nh), interpolation=cv2.INTER_AREA)
    return canvas


def tile(
    images: Sequence[np.ndarray], columns: int | None = None, cell=(320, 240), gap: int = 4
) -> np.ndarray:
    """Images in a grid of ``columns`` (default: about square), each fitted into ``cell``."""
    if not images:
        raise ValueError("no images to tile")
    columns = columns or math.ceil(math.sqrt(len(images)))
    rows = math.ceil(len(images) / columns)
    cw, ch = cell
    grid = np.full((rows * (ch + gap) + gap, columns * (cw + gap) + gap, 3), 255, np.uint8)
    for k, img in enumerate(images):
        r, c = divmod(k, columns)
        y, x = gap + r * (ch + gap), gap + c * (cw + gap)
        grid[y : y + ch, x : x + cw] = fit(img, cw, ch)
    return grid


def caption(rgb: np.ndarray, text: str) -> np.ndarray:
    """``rgb`` with a one-line caption strip on top."""
    strip = np.full((22, rgb.shape[1], 3), 255, np.uint8)
    cv2.putText(
        strip, text[:80], (4, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA
    )
    return np.vstack([strip, rgb])
