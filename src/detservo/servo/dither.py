"""Frame dithering: the detector sees the frame shifted by a few pixels, the boxes come back.

A one-stage detector's box depends on where the object falls on its anchor grid (SSDlite's
finest feature map has a 16 px stride at its 320 px input, 32 px on a 640 px frame): the
same object shifted by a fraction of a stride gets a box with another error. While the
base stands the camera hardly moves, so consecutive frames show the object at one grid
phase and their errors are one error repeated; a median over them cannot remove it.
Shifting frame ``k`` by the ``k``-th offset ``(dx_k, dy_k)`` of :data:`DITHER_PATTERN`
times ``d`` pixels gives the median frames at several phases:

    frame'(u, v) = frame(u - dx_k, v - dy_k)      (edge pixels repeated)
    box = box' - (dx_k, dy_k, dx_k, dy_k)

Integer pixel shifts only, so the frame is copied, never interpolated.
"""

from __future__ import annotations

import numpy as np

from detservo.servo.tracking import Detection

#: offsets in units of the dither amplitude: the centre, then right, left, down, up
DITHER_PATTERN = ((0, 0), (1, 0), (-1, 0), (0, 1), (0, -1))


def dither_offset(k: int, amplitude_px: int) -> tuple[int, int]:
    """The ``k``-th offset (pixels, x right and y down) of the cyclic pattern."""
    ox, oy = DITHER_PATTERN[k % len(DITHER_PATTERN)]
    return ox * amplitude_px, oy * amplitude_px


def shift_frame(frame: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """``frame`` moved by ``(dx, dy)`` pixels (x right, y down); uncovered rows and
    columns repeat the nearest edge pixel, as ``cv2.BORDER_REPLICATE`` does."""
    h, w = frame.shape[:2]
    if abs(dx) >= w or abs(dy) >= h:
        raise ValueError(f"shift ({dx}, {dy}) px does not fit a {w} x {h} frame")
    pad = [(max(dy, 0), max(-dy, 0)), (max(dx, 0), max(-dx, 0))] + [(0, 0)] * (frame.ndim - 2)
    padded = np.pad(frame, pad, mode="edge")
    y0, x0 = max(-dy, 0), max(-dx, 0)
    return padded[y0 : y0 + h, x0 : x0 + w]


def unshift_detections(detections, dx: int, dy: int) -> list[Detection]:
    """Detections of a frame shifted by ``(dx, dy)``, in the original frame's pixels."""
    out = []
    for d in detections:
        d = Detection.coerce(d)
        x1, y1, x2, y2 = d.box
        out.append(Detection((x1 - dx, y1 - dy, x2 - dx, y2 - dy), d.class_id, d.score))
    return out
