"""Evaluation: matching, darknet-style and COCO-style AP, F1, inferences/s, report, plots.

``evaluate(split, predictions, class_names)`` scores COCO-format detections
against a canonical split; see :mod:`detservo.evaluation.metrics`.
"""

from detservo.evaluation.metrics import evaluate

__all__ = ["evaluate"]
