"""A trained checkpoint as a frame -> detections function (the reference the export is checked against)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from detservo.errors import DetservoError
from detservo.export.runtime import RawDetections


def load_torch_model(
    checkpoint: str | Path,
    score_threshold: float | None = None,
    max_detections: int | None = None,
    proposals: int | None = None,
) -> tuple[torch.nn.Module, dict[str, Any]]:
    """The eval-mode model of a checkpoint (ours: model_name, num_classes, input_size, spec).
    The limits default to the checkpoint's recipe (``proposals``: the recipe key of that
    name, R-CNN only, see :func:`~detservo.training.registry.set_inference_limits`)."""
    from detservo.training.checkpoint import FORMAT, load_checkpoint, model_state
    from detservo.training.registry import build_model, set_inference_limits

    ck = load_checkpoint(checkpoint)
    if ck.get("format") != FORMAT:
        raise DetservoError(
            "not a detservo checkpoint (needs model_name, num_classes, input_size, spec)",
            where=checkpoint,
        )
    recipe = ck.get("recipe") or {}
    scales = recipe.get("anchor_scales")
    model = build_model(
        ck["model_name"],
        int(ck["num_classes"]),
        int(ck["input_size"]),
        tuple(scales) if scales is not None else None,
        input_width=recipe.get("input_width"),
        letterbox=bool(recipe.get("letterbox", False)),
    )
    _load_weights(model, model_state(ck), ck, checkpoint)
    model.eval()
    set_inference_limits(
        model,
        recipe.get("val_score_threshold", 0.001) if score_threshold is None else score_threshold,
        recipe.get("max_detections", 100) if max_detections is None else max_detections,
        recipe.get("proposals") if proposals is None else proposals,
    )
    return model, ck


def _load_weights(model: torch.nn.Module, state: dict, ck: dict[str, Any], where) -> None:
    """Load ``state`` into ``model``; one line naming the checkpoint where the tensors do
    not fit (missing, unexpected or of another shape)."""
    what = f"a {ck['model_name']} with {ck['num_classes']} classes at input {ck['input_size']}"
    try:
        result = model.load_state_dict(state, strict=False)
    except RuntimeError as exc:  # a tensor of another shape
        lines = [x.strip() for x in str(exc).splitlines() if x.strip().startswith("size mismatch")]
        detail = lines[0][:200] if lines else type(exc).__name__
        raise DetservoError(
            f"checkpoint weights do not fit {what} ({detail})", where=where
        ) from None
    problems = [
        f"{len(keys)} {kind} (first: {keys[0]})"
        for kind, keys in (("missing", result.missing_keys), ("unexpected", result.unexpected_keys))
        if keys
    ]
    if problems:
        raise DetservoError(
            f"checkpoint weights do not fit {what}: tensors {', '.join(problems)}", where=where
        )


def class_names(ck: dict[str, Any]) -> list[str]:
    return [c["name"] for c in ck["spec"]["classes"]]


def frame_tensor(frame_rgb: np.ndarray) -> torch.Tensor:
    """(H, W, 3) uint8 RGB -> (3, H, W) float32 in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(frame_rgb)).permute(2, 0, 1).float().div_(255.0)


@torch.inference_mode()
def torch_detect(model: torch.nn.Module, frame_rgb: np.ndarray) -> RawDetections:
    """Detections of one RGB frame in its pixels; class ids 0-based (torchvision label - 1)."""
    out = model([frame_tensor(frame_rgb)])[0]
    return RawDetections(
        out["boxes"].double().numpy().reshape(-1, 4),
        out["labels"].numpy().astype(np.int64) - 1,
        out["scores"].double().numpy(),
    )
