"""Model registry: any torchvision detection builder by name, with the class head fitted.

torchvision's detectors count the background as class 0, so a dataset with N
classes gets ``num_classes = N + 1`` and label ``k`` is passed as ``k + 1``.

Weights:
- ``none``: random initialisation (no backbone weights either);
- ``coco``: torchvision's COCO weights through its weights API and cache
  (``$TORCH_HOME/hub/checkpoints``); offline, a one-line error names the file to
  download and where to put it;
- a path: a checkpoint of ours or a plain torchvision state dict.
In the last two cases the class head is adapted: every tensor whose name and
shape match is copied; the class-specific layers (other shape) stay freshly
initialised. The names of the copied and the re-initialised tensors are returned.
"""

from __future__ import annotations

import urllib.error
from pathlib import Path

import torch
import torchvision
from torchvision.models import detection
from torchvision.models.detection.anchor_utils import DefaultBoxGenerator
from torchvision.models.detection.transform import GeneralizedRCNNTransform

from detservo.errors import DetservoError
from detservo.training import dfl_detector, fcos_mobilenet
from detservo.training.box_loss import with_iou_loss
from detservo.training.letterbox import use_letterbox

OWN_BUILDERS = {
    fcos_mobilenet.NAME: fcos_mobilenet.fcos_mobilenet_v3_large_fpn,
    fcos_mobilenet.LITE_NAME: fcos_mobilenet.fcoslite_mobilenet_v3_large_fpn,
    dfl_detector.NAME: dfl_detector.dfl_mobilenet_v3_large_pan,
}
"""Detectors torchvision has the parts of but no builder for (name -> builder)."""


def available_models() -> list[str]:
    return [
        m
        for m in torchvision.models.list_models(module=detection)
        if not m.startswith(("keypoint", "mask"))
    ] + sorted(OWN_BUILDERS)


MIN_SSDLITE_INPUT = 64
"""Smallest square input for SSDlite: its first detection map is input / 16 cells wide
(4 at 64 px; from the third map on, every map is 1 x 1 there)."""


def longer_side_cap(shorter_side: int) -> int:
    """The resize's cap on the longer side for a shorter side of ``shorter_side`` px in the
    models that resize to a shorter side: round(4 s / 3), so 4:3 frames fit whole."""
    return round(shorter_side * 4 / 3)


def _builder_kwargs(name: str, input_size: int, input_width: int | None) -> dict:
    if name.startswith("ssdlite320"):
        for key, value in (("input_size", input_size), ("input_width", input_width)):
            if value is not None and value < MIN_SSDLITE_INPUT:
                raise DetservoError(f"{name} needs {key} >= {MIN_SSDLITE_INPUT}, got {value}")
        return {}
    if input_width is not None:
        raise DetservoError(f"input_width applies to SSDlite models only, not {name}")
    if name.startswith("ssd300"):
        if input_size != 300:
            raise DetservoError(f"{name} has a fixed 300 x 300 input; set input_size: 300")
        return {}
    # R-CNN, RetinaNet, FCOS: resize so the shorter side is input_size (4:3 images fit)
    return {"min_size": input_size, "max_size": longer_side_cap(input_size)}


def build_model(
    name: str,
    num_classes: int,
    input_size: int,
    anchor_scales: tuple[float, float] | None = None,
    input_width: int | None = None,
    iou_loss: str = "none",
    letterbox: bool = False,
) -> torch.nn.Module:
    """A randomly initialised detector for ``num_classes`` dataset classes (+ background).

    SSDlite's fixed input is ``input_width`` x ``input_size`` (width x height; None:
    square); ``letterbox`` (SSD models only) pads a frame of another aspect to it instead of
    stretching it (:mod:`detservo.training.letterbox`). ``iou_loss`` (SSD models only) adds an IoU box loss to smooth L1
    (:mod:`detservo.training.box_loss`).

    ``anchor_scales = (s_min, s_max)`` (SSD models only) replaces the default boxes'
    scale range. For the m feature maps the anchor side at level k is
    ``s_k = s_min + (s_max - s_min) k / (m - 1)`` times the input size (plus the
    geometric mean with ``s_{k+1}``, and the aspect-ratio variants), as in the SSD
    paper. torchvision's SSDlite uses (0.2, 0.95): the smallest anchor is 64 px at
    320 input, too big for objects of 10-20 px. The anchors per location, and so the
    head's shapes, stay the same, so COCO weights still fit.
    """
    if name not in available_models():
        raise DetservoError(
            f"unknown model '{name}' (torchvision detection models: {', '.join(available_models())})"
        )
    kwargs = _builder_kwargs(name, input_size, input_width)
    if name in OWN_BUILDERS:
        model = OWN_BUILDERS[name](num_classes + 1, **kwargs)
    else:
        model = torchvision.models.get_model(
            name, weights=None, weights_backbone=None, num_classes=num_classes + 1, **kwargs
        )
    width = input_width or input_size
    if name.startswith("ssdlite320") and (input_size, width) != (320, 320):
        _set_fixed_input(model, input_size, width)
    if letterbox:
        if not name.startswith("ssd"):
            raise DetservoError(f"letterbox applies to SSD models only, not {name}")
        use_letterbox(model)
    if iou_loss != "none":
        with_iou_loss(model, iou_loss)
    if hasattr(model, "rpn"):
        # torchvision's MobileNetV3 R-CNNs drop proposals under objectness 0.05. On a frame
        # where none passes, torch returns no detections but the exported graph fails
        # (onnxruntime cannot reshape the empty proposal set in the box decoder). 0.0 is
        # torchvision's floor for its other R-CNNs; the top-k and NMS still bound the count.
        model.rpn.score_thresh = 0.0
    if anchor_scales is not None:
        generator = getattr(model, "anchor_generator", None)
        if not isinstance(generator, DefaultBoxGenerator):
            raise DetservoError(f"anchor_scales applies to SSD models only, not {name}")
        low, high = anchor_scales
        if not 0 < low < high <= 1:
            raise DetservoError(
                f"anchor_scales must satisfy 0 < min < max <= 1, got {anchor_scales}"
            )
        model.anchor_generator = DefaultBoxGenerator(
            generator.aspect_ratios, min_ratio=low, max_ratio=high, clip=generator.clip
        )
    return model


def _set_fixed_input(model: torch.nn.Module, height: int, width: int) -> None:
    """Run an SSD at a ``width`` x ``height`` input instead of its builder's fixed one.

    torchvision hard-codes 320 x 320 in ``ssdlite320_mobilenet_v3_large``; only the
    transform knows it. The network is fully convolutional and the default boxes are
    laid out per feature map (relative to the input), so the weights' shapes do not
    change: a 320 model's weights load into a 512 one. Feature maps at input 512: 32,
    16, 8, 4, 2, 1 cells (320: 20, 10, 5, 3, 2, 1).

    A 4:3 input (e.g. 427 x 320) keeps a 640 x 480 frame's proportions: every box is
    scaled by the same factor in x and y, where the square input halves widths but
    shrinks heights by only 1.5. The default boxes are fractions of the input's width
    and height (torchvision's ``DefaultBoxGenerator``), so on a 4:3 input a square
    default box is 4:3 in pixels; the aspect-ratio variants (1:2, 2:1, 1:3, 3:1 of the
    input) still cover the RCLL boxes."""
    t = model.transform
    model.transform = GeneralizedRCNNTransform(
        min(height, width),
        max(height, width),
        t.image_mean,
        t.image_std,
        size_divisible=1,
        fixed_size=(width, height),  # torchvision's order: (width, height)
    )


def set_inference_limits(
    model: torch.nn.Module,
    score_threshold: float,
    max_detections: int,
    proposals: int | None = None,
) -> None:
    """The score floor and per-image detection cap the model applies at inference, and for an
    R-CNN the RPN proposals its box head scores per image (``proposals``; None keeps the
    builder's: torchvision's 1000).

    ``proposals`` N sets both of torchvision's test-time counts, as its low-resolution
    MobileNetV3 builder does (150): the top N anchors per feature level before the RPN's
    NMS, the top N boxes per image after it. The box head's two fully connected layers cost
    about 26 MFLOP per proposal, so at 1000 proposals they outweigh the backbone on a
    640 x 480 frame several times over; the box head's cost falls in proportion to N.
    """
    target = model.roi_heads if hasattr(model, "roi_heads") else model
    target.score_thresh = score_threshold
    target.detections_per_img = max_detections
    if proposals is None:
        return
    rpn = _rcnn_part(model, "rpn", "the proposal count")
    if proposals < 1:
        raise DetservoError(f"the proposal count must be >= 1, got {proposals}")
    rpn._pre_nms_top_n["testing"] = int(proposals)
    rpn._post_nms_top_n["testing"] = int(proposals)


def inference_proposals(model: torch.nn.Module) -> int | None:
    """The RPN proposals an R-CNN keeps per image at inference (None for other models)."""
    rpn = getattr(model, "rpn", None)
    return None if rpn is None else int(rpn._post_nms_top_n["testing"])


def set_roi_samples(model: torch.nn.Module, samples: int) -> None:
    """Proposals sampled per training image for an R-CNN's box head (torchvision: 512).

    The box head's two fully connected layers take each sampled RoI's 7 x 7 x 256
    pooled features, about 26 MFLOP per RoI forward; at 512 RoIs they cost several times
    the MobileNetV3 backbone on a 640 x 480 frame. Inference is unaffected: it scores the
    RPN's top proposals, not a sample.
    """
    _rcnn_part(model, "roi_heads", "roi_samples").fg_bg_sampler.batch_size_per_image = samples


def _rcnn_part(model: torch.nn.Module, part: str, setting: str) -> torch.nn.Module:
    """``model.<part>`` of an R-CNN; a one-line error naming ``setting`` for other models."""
    module = getattr(model, part, None)
    if module is None:
        raise DetservoError(f"{setting} applies to R-CNN models only, not {type(model).__name__}")
    return module


def coco_state_dict(name: str) -> dict[str, torch.Tensor]:
    """torchvision's COCO weights for ``name`` (downloaded once into the torch hub cache)."""
    if name in OWN_BUILDERS:
        raise DetservoError(
            f"{name} has no COCO weights; start it from an SSDlite export's backbone "
            "(--weights MODEL.onnx) or from none"
        )
    weights = torchvision.models.get_model_weights(name).DEFAULT
    filename = weights.url.rsplit("/", 1)[-1]
    target = Path(torch.hub.get_dir()) / "checkpoints" / filename
    try:
        return weights.get_state_dict(progress=True, check_hash=False)
    except (urllib.error.URLError, ConnectionError, TimeoutError, OSError) as exc:
        raise DetservoError(
            f"cannot download COCO weights for {name} ({exc.__class__.__name__}); offline? "
            f"download {weights.url} and put it at {target}"
        ) from None


def adapt_state_dict(
    model: torch.nn.Module, state: dict[str, torch.Tensor]
) -> tuple[list[str], list[str]]:
    """Copy every tensor of ``state`` whose name and shape fit ``model``; returns (copied, kept)."""
    own = model.state_dict()
    fitting = {k: v for k, v in state.items() if k in own and own[k].shape == v.shape}
    if not fitting:
        raise DetservoError("the weights share no tensor with this model (another architecture?)")
    own.update(fitting)
    model.load_state_dict(own)
    kept = sorted(k for k in own if k not in fitting)
    return sorted(fitting), kept
