"""The robot-side detector: an exported ONNX model and its card, frame in, detections out.

numpy, OpenCV and onnxruntime only. ``Detector(onnx_path)`` reads ``NAME.json`` beside
``NAME.onnx``, refuses (one-line :class:`~detservo.errors.DetservoError`) a model whose
sha256, class list, input size or preprocessing disagrees with the card, and is the
``detector`` callable :class:`~detservo.servo.api.VisualServo` takes:

    frame (H, W, 3) uint8 -> [Detection(box_xyxy, class_id, score), ...]

boxes in the frame's own pixels (any frame size; the runtime resizes to the model's
input and scales the boxes back), sorted by descending score. The pipeline is
:class:`detservo.export.runtime.OnnxModel`, the same code ``detservo eval`` runs on an
ONNX model, so both give the same detections.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from detservo.export.runtime import OnnxModel, RawDetections
from detservo.servo.api import ObjectClass
from detservo.servo.tracking import Detection


class Detector:
    """``Detector(onnx_path, colour="BGR")``: call it with a camera frame.

    ``colour``: the channel order of the frames it will get (OpenCV cameras: BGR).
    ``score_threshold``: default the card's. ``threads``: onnxruntime intra-op threads
    (default all cores).
    """

    def __init__(
        self,
        onnx_path: str | Path,
        colour: str = "BGR",
        score_threshold: float | None = None,
        threads: int | None = None,
        card: str | Path | None = None,
    ):
        if colour not in ("RGB", "BGR"):
            from detservo.errors import DetservoError

            raise DetservoError(f"colour must be 'RGB' or 'BGR', not {colour!r}")
        self.colour = colour
        self.model = OnnxModel(
            onnx_path, card=card, threads=threads, score_threshold=score_threshold
        )
        self.card = self.model.card

    @property
    def classes(self) -> list[ObjectClass]:
        """Class names and physical sizes (m) in id order, for VisualServo(classes=...)."""
        return [ObjectClass(c["name"], c.get("width"), c.get("height")) for c in self.model.classes]

    def detect_raw(self, frame: np.ndarray, colour: str | None = None) -> RawDetections:
        return self.model(frame, colour or self.colour)

    def __call__(self, frame: np.ndarray, colour: str | None = None) -> list[Detection]:
        d = self.detect_raw(frame, colour)
        return [
            Detection(tuple(float(v) for v in box), int(c), float(s))
            for box, c, s in zip(d.boxes, d.class_ids, d.scores, strict=True)
        ]
