"""The robot-side detector: an exported ONNX model and its card, frame in, detections out.

numpy, OpenCV and onnxruntime only. ``Detector(onnx_path)`` reads ``NAME.json`` beside
``NAME.onnx``, refuses (one-line :class:`~detservo.errors.DetservoError`) a model whose
sha256, class list, input size or preprocessing disagrees with the card, or whose graph's
inputs and outputs are not the layout of the card's graph kind (names, element types,
ranks, sizes: :mod:`detservo.export.layout`), and is the
``detector`` callable :class:`~detservo.servo.api.VisualServo` takes:

    frame (H, W, 3) uint8 -> [Detection(box_xyxy, class_id, score), ...]

boxes in the frame's own pixels (any frame size; the runtime resizes to the model's
input and scales the boxes back), sorted by descending score. The pipeline is
:class:`detservo.export.runtime.OnnxModel`, the same code ``detservo eval`` runs on an
ONNX model, so both give the same detections, but for one step: where the card has a
``calibration`` (``detservo calibrate``: the model's boxes of class k are r_k times as
wide as the object in the robot's own frames, median over the close range), the
Detector undoes that bias about each box's centre,

    u1' = u_c - (u2 - u1) / (2 r_k),   u2' = u_c + (u2 - u1) / (2 r_k),   u_c = (u1 + u2) / 2,

since the servo's depth is ``z = f W / w`` and a width r_k too wide puts the object
a fraction 1 - 1/r_k nearer than it is. ``calibrated=False`` gives the raw boxes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from detservo.export.card import width_ratios
from detservo.export.runtime import OnnxModel, RawDetections
from detservo.servo.api import ObjectClass
from detservo.servo.tracking import Detection


class Detector:
    """``Detector(onnx_path, colour="BGR")``: call it with a camera frame.

    ``colour``: the channel order of the frames it will get (OpenCV cameras: BGR).
    ``score_threshold``: default the card's. ``threads``: onnxruntime intra-op threads
    (default all cores). ``calibrated``: apply the card's width calibration (module doc).
    """

    def __init__(
        self,
        onnx_path: str | Path,
        colour: str = "BGR",
        score_threshold: float | None = None,
        threads: int | None = None,
        card: str | Path | None = None,
        calibrated: bool = True,
    ):
        if colour not in ("RGB", "BGR"):
            from detservo.errors import DetservoError

            raise DetservoError(f"colour must be 'RGB' or 'BGR', not {colour!r}")
        self.colour = colour
        self.model = OnnxModel(
            onnx_path, card=card, threads=threads, score_threshold=score_threshold
        )
        self.card = self.model.card
        ratios = width_ratios(self.card) if calibrated else [1.0] * len(self.card["classes"])
        self.width_ratios = np.asarray(ratios, dtype=np.float64)

    @property
    def classes(self) -> list[ObjectClass]:
        """Class names and physical sizes (m) in id order, for VisualServo(classes=...)."""
        return [ObjectClass(c["name"], c.get("width"), c.get("height")) for c in self.model.classes]

    def detect_raw(self, frame: np.ndarray, colour: str | None = None) -> RawDetections:
        """The model's detections as ``detservo eval`` scores them (no calibration)."""
        return self.model(frame, colour or self.colour)

    def __call__(self, frame: np.ndarray, colour: str | None = None) -> list[Detection]:
        d = self.detect_raw(frame, colour)
        boxes = narrow_boxes(d.boxes, d.class_ids, self.width_ratios)
        return [
            Detection(tuple(float(v) for v in box), int(c), float(s))
            for box, c, s in zip(boxes, d.class_ids, d.scores, strict=True)
        ]


def narrow_boxes(boxes, class_ids, ratios) -> np.ndarray:
    """Boxes xyxy (N, 4) with each width divided by ``ratios[class_id]`` about the box
    centre (module doc); heights unchanged."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4).copy()
    r = np.asarray(ratios, dtype=np.float64)[np.asarray(class_ids, dtype=np.int64)]
    centre, half = 0.5 * (b[:, 0] + b[:, 2]), 0.5 * (b[:, 2] - b[:, 0]) / r
    b[:, 0], b[:, 2] = centre - half, centre + half
    return b
