"""Running an exported model with onnxruntime: preprocessing, the session, postprocessing.

numpy, OpenCV and onnxruntime only (the robot side runs this; no torch).

Preprocessing (card ``input``): a frame (H0, W0, 3) uint8, BGR or RGB, becomes RGB
float32 x / 255, resized to the input W x H by bilinear interpolation with
half-pixel centres (``cv2.resize`` INTER_LINEAR on float32, what torchvision's
``interpolate(..., mode="bilinear", align_corners=False)`` computes), then NCHW.
Mean / std normalisation is inside the graph.

A card whose ``input.resize`` is the letterbox first pads the frame with grey (127.5)
at its bottom or right to the input's aspect, H1 x W1 (:mod:`detservo.export.letterbox`),
and resizes that instead.

Postprocessing maps boxes from input pixels back to the frame:
x0 = x * W1 / W, y0 = y * H1 / H, with (H1, W1) = (H0, W0) for the stretch; the
letterbox's boxes are clipped to the frame.
"""

from __future__ import annotations

import numbers
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from detservo.errors import DetservoError
from detservo.export.card import LETTERBOX, card_path, check_contract, read_card, validate_card
from detservo.export.letterbox import GREY, padded_size


@dataclass
class RawDetections:
    """Detections of one frame: boxes (N, 4) xyxy frame pixels, class ids (N,), scores (N,)."""

    boxes: np.ndarray
    class_ids: np.ndarray
    scores: np.ndarray

    def __len__(self) -> int:
        return len(self.scores)


def box_iou_one(box: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """IoU of one xyxy box with each of ``boxes``: |A n B| / (|A| + |B| - |A n B|)."""
    w = np.clip(np.minimum(box[2], boxes[:, 2]) - np.maximum(box[0], boxes[:, 0]), 0, None)
    h = np.clip(np.minimum(box[3], boxes[:, 3]) - np.maximum(box[1], boxes[:, 1]), 0, None)
    inter = w * h
    area = (box[2] - box[0]) * (box[3] - box[1])
    areas = (boxes[:, 2] - boxes[:, 0]) * (boxes[:, 3] - boxes[:, 1])
    union = area + areas - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Greedy NMS: indices kept, by descending score; a box goes if IoU > threshold with a kept one.

    OpenCV's ``dnn.NMSBoxes`` (C++, same rule and IoU as torchvision's ``nms``; about 5x
    faster than a numpy loop for a few hundred boxes). A box of zero or negative width
    or height (a point's box clipped at the input's edge) overlaps nothing: torchvision
    keeps every such box (its IoU with another is 0, or 0 / 0 between two of them), where
    NMSBoxes counts two empty boxes as the same; they bypass it.
    """
    if len(boxes) == 0:
        return np.zeros(0, dtype=np.int64)
    empty = (boxes[:, 2] <= boxes[:, 0]) | (boxes[:, 3] <= boxes[:, 1])
    rest = np.flatnonzero(~empty)
    keep = np.flatnonzero(empty)
    if rest.size:
        b = boxes[rest]
        xywh = np.column_stack([b[:, :2], b[:, 2:] - b[:, :2]]).astype(np.float64)
        s = scores[rest].astype(np.float64)
        # NMSBoxes wants a score threshold >= 0 and keeps scores above it: shift to >= 1
        shifted = (s - min(float(s.min()), 0.0) + 1.0).tolist()
        kept = cv2.dnn.NMSBoxes(xywh.tolist(), shifted, 0.0, iou_threshold)
        keep = np.concatenate([keep, rest[np.asarray(kept, dtype=np.int64).reshape(-1)]])
    return keep[np.argsort(-scores[keep], kind="stable")]


def batched_nms(boxes, scores, labels, iou_threshold: float) -> np.ndarray:
    """NMS within each label; the kept indices over all labels, by descending score."""
    keep = [
        np.flatnonzero(labels == c)[nms(boxes[labels == c], scores[labels == c], iou_threshold)]
        for c in np.unique(labels)
    ]
    if not keep:
        return np.zeros(0, dtype=np.int64)
    idx = np.concatenate(keep)
    return idx[np.argsort(-scores[idx], kind="stable")]


def box_voting(
    kept: np.ndarray, boxes: np.ndarray, scores: np.ndarray, labels: np.ndarray, iou: float
) -> np.ndarray:
    """Each kept box (indices ``kept`` into ``boxes``) replaced by the score-weighted mean
    of the candidates of its class that overlap it by IoU >= ``iou`` (itself included):

        b_k <- sum_j s_j b_j / sum_j s_j,   j: label_j = label_k, IoU(b_k, b_j) >= iou

    NMS keeps the single best-scoring box of a cluster; its neighbours are other
    estimates of the same object's edges, and their weighted mean is a better one
    (box voting, Gidaris and Komodakis 2015). Scores and the kept set are unchanged."""
    voted = boxes[kept].copy()
    for k, i in enumerate(kept):
        same = np.flatnonzero(labels == labels[i])
        near = same[box_iou_one(boxes[i], boxes[same]) >= iou]
        w = scores[near]
        voted[k] = (w[:, None] * boxes[near]).sum(0) / w.sum()
    return voted


def ssd_postprocess(
    boxes: np.ndarray,
    scores: np.ndarray,
    score_threshold: float,
    nms_iou: float,
    topk: int,
    max_detections: int,
    voting_iou: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """torchvision's SSD postprocessing on the raw graph's outputs.

    Per class c: the anchors with score > threshold, the top ``topk`` of them; then NMS
    per class at ``nms_iou`` and the ``max_detections`` best over all classes; with
    ``voting_iou``, each kept box is then averaged with its class's candidates
    (:func:`box_voting`).
    """
    all_boxes, all_scores, all_labels = [], [], []
    for c in range(scores.shape[1]):
        s = scores[:, c]
        idx = np.flatnonzero(s > score_threshold)
        if idx.size > topk:
            idx = idx[np.argpartition(-s[idx], topk - 1)[:topk]]
        all_boxes.append(boxes[idx])
        all_scores.append(s[idx])
        all_labels.append(np.full(idx.size, c, dtype=np.int64))
    b = np.concatenate(all_boxes).astype(np.float64)
    s = np.concatenate(all_scores).astype(np.float64)
    lab = np.concatenate(all_labels)
    keep = batched_nms(b, s, lab, nms_iou)[:max_detections]
    kept_boxes = b[keep] if voting_iou is None else box_voting(keep, b, s, lab, voting_iou)
    return kept_boxes, lab[keep], s[keep]


def points_postprocess(
    boxes: np.ndarray,
    scores: np.ndarray,
    level_points: list[int],
    score_threshold: float,
    nms_iou: float,
    topk: int,
    max_detections: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """torchvision's FCOS postprocessing on the ``points-raw`` graph's outputs.

    ``boxes`` (P, 4) and ``scores`` (P, C) hold the points level by level,
    ``level_points`` of them per level. Per level: its (point, class) pairs with
    score > ``score_threshold``, the top ``topk`` of them (over the level's P_l x C
    pairs, not per class); then NMS per class over all levels at ``nms_iou`` and the
    ``max_detections`` best. Returns boxes (N, 4), class ids (N,) without background,
    scores (N,), by descending score.
    """
    n_classes = scores.shape[1]
    kept_points, kept_labels, kept_scores = [], [], []
    start = 0
    for n in level_points:
        s = scores[start : start + n].reshape(-1)  # pair k: point k // C, class k % C
        idx = np.flatnonzero(s > score_threshold)
        if idx.size > topk:
            idx = idx[np.argpartition(-s[idx], topk - 1)[:topk]]
        kept_points.append(start + idx // n_classes)
        kept_labels.append(idx % n_classes)
        kept_scores.append(s[idx])
        start += n
    points = np.concatenate(kept_points)
    b = boxes[points].astype(np.float64)
    s = np.concatenate(kept_scores).astype(np.float64)
    lab = np.concatenate(kept_labels).astype(np.int64)
    keep = batched_nms(b, s, lab, nms_iou)[:max_detections]
    return b[keep], lab[keep], s[keep]


def session_options(threads: int | None):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = threads or os.cpu_count() or 1
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.log_severity_level = 3  # errors only (QDQ models log every folded initializer)
    return so


class OnnxModel:
    """An exported model and its card, the card's fields and the contract checked at load
    (:func:`~detservo.export.card.validate_card`, :func:`~detservo.export.card.check_contract`:
    checksum, sealed fields, and the graph's inputs and outputs against its kind's layout,
    :mod:`~detservo.export.layout`).

    ``__call__(frame, colour)`` -> :class:`RawDetections` in the frame's pixels.
    ``score_threshold`` defaults to the card's (the robot default); evaluation passes a
    low floor.
    """

    def __init__(
        self,
        onnx_path: str | Path,
        card: str | Path | dict | None = None,
        threads: int | None = None,
        score_threshold: float | None = None,
    ):
        import onnxruntime as ort

        self.path = Path(onnx_path)
        if score_threshold is not None and not (
            isinstance(score_threshold, numbers.Real)
            and not isinstance(score_threshold, bool)
            and 0.0 <= score_threshold <= 1.0
        ):
            raise DetservoError(f"score threshold must be in [0, 1], not {score_threshold!r}")
        if not self.path.is_file():
            raise DetservoError("ONNX model not found", where=self.path)
        if isinstance(card, dict):
            validate_card(card, where=self.path)
            self.card = card
        else:
            self.card = read_card(card or card_path(self.path))
        try:
            session = ort.InferenceSession(
                str(self.path), session_options(threads), providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own exception types
            first = (
                str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__
            )
            raise DetservoError(
                f"onnxruntime cannot load the model: {first}", where=self.path
            ) from None
        meta = session.get_modelmeta().custom_metadata_map
        inputs, outputs = session.get_inputs(), session.get_outputs()
        try:
            check_contract(self.card, self.path, meta, inputs, outputs, where=self.path)
        except DetservoError:
            del session  # a refused model's session (and its threads) goes now, not at a gc
            raise
        self.session = session
        self.input = inputs[0]
        inp = self.card["input"]
        self.width, self.height = int(inp["width"]), int(inp["height"])
        self.scale = float(inp["scale"])
        self.letterbox = inp["resize"] == LETTERBOX
        self.graph = self.card["graph"]
        post = self.card["postprocess"]
        self.score_threshold = float(
            post["score_threshold"] if score_threshold is None else score_threshold
        )
        self.nms_iou = float(post["nms_iou"])
        self.topk = int(post.get("topk_candidates") or 300)
        self.max_detections = int(post["max_detections"])
        voting = post.get("box_voting_iou")
        self.box_voting_iou = None if voting is None else float(voting)
        self.level_points = post.get("level_points")
        self.classes = list(self.card["classes"])
        self.threads = self.session.get_session_options().intra_op_num_threads

    @property
    def class_names(self) -> list[str]:
        return [c["name"] for c in self.classes]

    def preprocess(self, frame: np.ndarray, colour: str = "RGB") -> np.ndarray:
        """(H0, W0, 3) uint8 frame -> the graph's float32 input (see module docstring)."""
        frame = np.asarray(frame)
        if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
            raise DetservoError(
                f"expected an H x W x 3 uint8 frame, got shape {frame.shape} {frame.dtype}"
            )
        if colour not in ("RGB", "BGR"):
            raise DetservoError(f"colour must be 'RGB' or 'BGR', not {colour!r}")
        if colour == "BGR":
            frame = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
        x = frame.astype(np.float32)
        h1, w1 = self._resized_frame(x.shape[0], x.shape[1])
        if (h1, w1) != x.shape[:2]:
            canvas = np.full((h1, w1, 3), GREY / self.scale, np.float32)
            canvas[: x.shape[0], : x.shape[1]] = x
            x = canvas
        if x.shape[:2] != (self.height, self.width):
            x = cv2.resize(x, (self.width, self.height), interpolation=cv2.INTER_LINEAR)
        # scaled after the resize: the interpolation is linear, so only float rounding
        # changes, and the multiply runs on the model's input, not on the larger frame
        x *= np.float32(self.scale)
        x = np.ascontiguousarray(x.transpose(2, 0, 1))
        return x[None] if self.card["input"]["layout"] == "NCHW" else x

    def _resized_frame(self, h0: int, w0: int) -> tuple[int, int]:
        """The size of the frame the resize takes: padded to the input's aspect for the
        letterbox, the frame itself for the stretch."""
        return padded_size(h0, w0, self.height, self.width) if self.letterbox else (h0, w0)

    def run_graph(self, x: np.ndarray) -> list[np.ndarray]:
        return self.session.run(None, {self.input.name: x})

    def postprocess(self, outputs: list[np.ndarray], frame_shape) -> RawDetections:
        if self.graph == "ssd-raw":
            boxes, labels, scores = ssd_postprocess(
                outputs[0],
                outputs[1],
                self.score_threshold,
                self.nms_iou,
                self.topk,
                self.max_detections,
                self.box_voting_iou,
            )
        elif self.graph == "points-raw":
            boxes, labels, scores = points_postprocess(
                outputs[0],
                outputs[1],
                self.level_points,
                self.score_threshold,
                self.nms_iou,
                self.topk,
                self.max_detections,
            )
        else:
            boxes, labels, scores = outputs
            keep = scores > self.score_threshold
            boxes = boxes[keep].astype(np.float64)
            labels = labels[keep].astype(np.int64) - 1  # background 0 in torchvision
            scores = scores[keep].astype(np.float64)
            boxes, labels, scores = (
                boxes[: self.max_detections],
                labels[: self.max_detections],
                scores[: self.max_detections],
            )
        h0, w0 = frame_shape[:2]
        h1, w1 = self._resized_frame(h0, w0)
        boxes = boxes.reshape(-1, 4) * np.array([w1 / self.width, h1 / self.height] * 2)
        if (h1, w1) != (h0, w0):
            boxes = np.clip(boxes, 0, [w0, h0, w0, h0])
        return RawDetections(boxes, labels, scores)

    def __call__(self, frame: np.ndarray, colour: str = "RGB") -> RawDetections:
        return self.postprocess(self.run_graph(self.preprocess(frame, colour)), frame.shape)


def load_onnx_model(path, **kw: Any) -> OnnxModel:
    return OnnxModel(path, **kw)
