"""The letterbox transform of a fixed-input (SSD) model: each image is padded with grey at
its bottom or right to the input's aspect before torchvision's resize stretches it to the
input (:mod:`detservo.export.letterbox` has the geometry), so a portrait frame keeps its
proportions in a landscape input and the other way round; detections come back in the
frame's pixels. The ONNX runtime pads the same way (card ``input.resize``).

The padding is added after torchvision's normalisation, as (0.5 - mean) / std per channel:
the normalised value of a grey 0.5 pixel, what the runtime pads with before the graph's
normalisation.
"""

from __future__ import annotations

import torch
from torchvision.models.detection.transform import GeneralizedRCNNTransform, resize_boxes

from detservo.export.letterbox import GREY, padded_size


class LetterboxTransform(GeneralizedRCNNTransform):
    """torchvision's transform with a fixed ``(width, height)`` input, letterboxed."""

    def _padded(self, h: int, w: int) -> tuple[int, int]:
        width, height = self.fixed_size
        return padded_size(h, w, height, width)

    def resize(self, image: torch.Tensor, target=None):
        h, w = image.shape[-2:]
        h1, w1 = self._padded(h, w)
        if (h1, w1) != (h, w):
            mean = torch.as_tensor(self.image_mean, dtype=image.dtype, device=image.device)
            std = torch.as_tensor(self.image_std, dtype=image.dtype, device=image.device)
            canvas = ((GREY - mean) / std)[:, None, None].expand(-1, h1, w1).clone()
            canvas[:, :h, :w] = image
            image = canvas
        return super().resize(image, target)

    def postprocess(self, result, image_shapes, original_image_sizes):
        if self.training:
            return result
        for pred, im_s, (h, w) in zip(result, image_shapes, original_image_sizes, strict=True):
            boxes = resize_boxes(pred["boxes"], im_s, self._padded(int(h), int(w)))
            boxes[:, 0::2] = boxes[:, 0::2].clamp(0, int(w))
            boxes[:, 1::2] = boxes[:, 1::2].clamp(0, int(h))
            pred["boxes"] = boxes
        return result


def use_letterbox(model: torch.nn.Module) -> None:
    """Give a fixed-input model (SSD) the letterbox transform in place of its stretch."""
    t = model.transform
    if getattr(t, "fixed_size", None) is None:
        raise ValueError("letterbox applies to fixed-input (SSD) models")
    model.transform = LetterboxTransform(
        t.min_size,
        t.max_size,
        t.image_mean,
        t.image_std,
        size_divisible=t.size_divisible,
        fixed_size=t.fixed_size,
    )


def is_letterboxed(model: torch.nn.Module) -> bool:
    return isinstance(model.transform, LetterboxTransform)
