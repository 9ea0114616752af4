"""Models to evaluate: a checkpoint (torch) or an exported ONNX model, one interface.

A runner has ``name``, ``kind`` ("checkpoint" | "onnx"), ``class_names``, ``threads``,
``detect(frame_rgb) -> RawDetections`` (frame pixels, 0-based class ids) and
``model_only(frame_rgb) -> callable`` (the network alone on a prepared input, for the
speed table). Both use the evaluation score floor (``EVAL_SCORE_FLOOR``) and the
per-image cap of the checkpoint's recipe / the card, so AP sees the low-score tail.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from detservo.datasets.canonical import Split
from detservo.errors import DetservoError
from detservo.export.runtime import RawDetections

EVAL_SCORE_FLOOR = 0.001


def model_display_name(path: Path) -> str:
    """``runs/ssd/weights/best.pt`` -> ``ssd-best``; ``export/fast.onnx`` -> ``fast``."""
    if path.parent.name == "weights" and path.parent.parent.name:
        return f"{path.parent.parent.name}-{path.stem}"
    return path.stem


class CheckpointRunner:
    kind = "checkpoint"

    def __init__(self, path: Path, threads: int):
        import torch

        from detservo.export.torch_model import class_names, load_torch_model

        torch.set_num_threads(threads)
        self.threads = threads
        self.path = path
        self.name = model_display_name(path)
        self.model, ck = load_torch_model(path, score_threshold=EVAL_SCORE_FLOOR)
        self.class_names = class_names(ck)
        self.model_name = ck["model_name"]
        self.operating_score = None  # a checkpoint has no card, so no robot floor

    def set_score_threshold(self, score: float) -> None:
        from detservo.training.registry import set_inference_limits

        target = self.model.roi_heads if hasattr(self.model, "roi_heads") else self.model
        set_inference_limits(self.model, score, target.detections_per_img)

    @property
    def score_threshold(self) -> float:
        target = self.model.roi_heads if hasattr(self.model, "roi_heads") else self.model
        return float(target.score_thresh)

    def detect(self, frame_rgb: np.ndarray) -> RawDetections:
        from detservo.export.torch_model import torch_detect

        return torch_detect(self.model, frame_rgb)

    def model_only(self, frame_rgb: np.ndarray) -> Callable[[], object]:
        """SSD: backbone + heads + box decoding on the resized, normalised input;
        other detectors: torchvision's forward on the prepared tensor (its internal
        resize and NMS cannot be split off)."""
        import torch

        from detservo.export.graph import SSDRawGraph, is_ssd
        from detservo.export.torch_model import frame_tensor

        if is_ssd(self.model):
            h, w = self.model.transform.fixed_size[1], self.model.transform.fixed_size[0]
            core = SSDRawGraph(self.model, h, w).eval()
            x = torch.rand(1, 3, h, w, generator=torch.Generator().manual_seed(0))

            def run():
                with torch.inference_mode():
                    core(x)

            return run
        t = frame_tensor(frame_rgb)

        def run_full():
            with torch.inference_mode():
                self.model([t])

        return run_full


class OnnxRunner:
    kind = "onnx"

    def __init__(self, path: Path, threads: int):
        from detservo.export.runtime import OnnxModel

        self.path = path
        self.name = model_display_name(path)
        self.model = OnnxModel(path, threads=threads, score_threshold=EVAL_SCORE_FLOOR)
        self.class_names = self.model.class_names
        self.threads = self.model.threads
        self.model_name = self.model.card.get("model_name", "?")
        self.operating_score = float(self.model.card["postprocess"]["score_threshold"])

    def set_score_threshold(self, score: float) -> None:
        self.model.score_threshold = score

    @property
    def score_threshold(self) -> float:
        return self.model.score_threshold

    def detect(self, frame_rgb: np.ndarray) -> RawDetections:
        return self.model(frame_rgb, "RGB")

    def model_only(self, frame_rgb: np.ndarray) -> Callable[[], object]:
        x = self.model.preprocess(frame_rgb, "RGB")
        return lambda: self.model.run_graph(x)


def load_runner(path: str | Path, threads: int | None = None):
    path = Path(path)
    threads = threads or os.cpu_count() or 1
    if not path.is_file():
        raise DetservoError("model not found", where=path)
    if path.suffix == ".onnx":
        return OnnxRunner(path, threads)
    if path.suffix in (".pt", ".pth"):
        return CheckpointRunner(path, threads)
    raise DetservoError("a model is a checkpoint (.pt) or an exported model (.onnx)", where=path)


def dataset_class_map(
    model_names: list[str], dataset_names: list[str], where=None
) -> list[int] | None:
    """Model class id -> dataset class id (-1: a class the dataset does not label), or None
    when the names agree in order. A model that detects more classes than the dataset labels
    (a base that also knows generic shapes, scored on RCLL renders) is scored on the
    dataset's classes alone; every dataset class must be among the model's."""
    if model_names == dataset_names:
        return None
    missing = [n for n in dataset_names if n not in model_names]
    if missing:
        raise DetservoError(
            f"model classes {model_names} lack the dataset's {missing} (dataset classes "
            f"{dataset_names})",
            where=where,
        )
    index = {n: k for k, n in enumerate(dataset_names)}
    return [index.get(n, -1) for n in model_names]


def to_coco_results(
    image_id: int, d: RawDetections, class_map: list[int] | None = None
) -> list[dict]:
    """COCO results of one image's detections; with ``class_map`` (:func:`dataset_class_map`)
    the class ids are mapped and the detections of unlabelled classes dropped."""
    out = []
    for box, c, s in zip(d.boxes.tolist(), d.class_ids.tolist(), d.scores.tolist(), strict=True):
        x0, y0, x1, y1 = box
        if class_map is not None:
            c = class_map[c]
        if x1 > x0 and y1 > y0 and c >= 0:
            out.append(
                {
                    "image_id": image_id,
                    "category_id": int(c),
                    "bbox": [x0, y0, x1 - x0, y1 - y0],
                    "score": float(s),
                }
            )
    return out


def predict_split(runner, split: Split, class_map: list[int] | None = None) -> list[dict]:
    """The runner's detections on every image of ``split`` (COCO results format), class
    ids mapped by ``class_map`` (:func:`to_coco_results`)."""
    from detservo.progress import track

    out: list[dict] = []
    for i in track(range(len(split)), f"{runner.name} on {split.name}"):
        rec = split.images[i]
        out.extend(to_coco_results(rec["id"], runner.detect(split.read_image(i)), class_map))
    return out
