"""A single-stage anchor-free detector for the fast tier: MobileNetV3, a PAN neck and a
decoupled head whose box edges are distributions.

The parts, from the published designs (PANet's path aggregation; GFL's distribution
focal and quality focal losses; TOOD's task-aligned assignment; the decoupled class and
box branches of YOLOX):

- **Body**: ``mobilenet_v3_large(reduced_tail=True)`` with SSDlite's BatchNorm, tapped
  after blocks 6, 12 and 16 (strides 8, 16, 32; 40, 112, 480 channels), as
  :mod:`detservo.training.fcos_mobilenet` does, so an SSDlite export gives it every
  backbone tensor (:mod:`detservo.training.backbone_transfer`).
- **Neck** (:class:`PanNeck`): 1 x 1 laterals to ``NECK_CHANNELS``; a top-down path
  (upsample x2, add, fuse) then a bottom-up path (3 x 3 depthwise stride-2, add, fuse);
  a fuse is a separable block (3 x 3 depthwise, 1 x 1 pointwise, BatchNorm, ReLU).
- **Head** (:class:`DecoupledHead`): per level a class and a box branch of
  ``HEAD_DEPTH`` separable blocks each; the class branch ends in C logits, the box branch
  in 4 (R + 1) edge logits (:mod:`detservo.training.dfl_losses`, R = ``REG_MAX``). The
  levels do not share weights: a convolution shared by levels with a BatchNorm per level
  folds into a different weight per level in the export, which could then not be
  trained on (:mod:`detservo.training.onnx_weights`); unshared, the head costs the same
  multiply-adds and holds 72,000 parameters (three classes) against 25,000.
- **Points**: level l of stride s_l has one point per cell at ((i + 0.5) s_l,
  (j + 0.5) s_l) in the padded input's pixels.
- **Training**: :func:`detservo.training.task_aligned.assign` per image; loss
  ``QFL / n + 2 GIoU / n + 0.25 DFL / n`` with n the sum of the soft class targets
  (GFL's weights), the box terms weighted by each positive's soft target.
- **Inference** (the same as torchvision's FCOS postprocessing, so that the
  ``points-raw`` export runs it on the robot side): score sigmoid(x); per level the
  (point, class) pairs above ``score_thresh``, the ``topk_candidates`` best of them;
  class-wise NMS at ``nms_thresh`` over all levels; the ``detections_per_img`` best.
- **Input**: torchvision's resize of the shorter side to ``min_size`` keeping the
  aspect (640 x 480 at 320 is 426 x 320), ``(x - 0.5) / 0.5``, zero-padded to a
  multiple of 32.

Classes count the background as torchvision's detectors do (``num_classes`` = N + 1,
labels 1 ... N); the head has N outputs.
"""

from __future__ import annotations

import functools
import math

import torch
import torch.nn.functional as F
from torchvision.models import mobilenet_v3_large
from torchvision.models._utils import IntermediateLayerGetter
from torchvision.models.detection.transform import GeneralizedRCNNTransform
from torchvision.ops import batched_nms, clip_boxes_to_image, generalized_box_iou_loss

from detservo.training import dfl_losses
from detservo.training.task_aligned import assign

NAME = "dfl_mobilenet_v3_large_pan"
NECK_CHANNELS = 64
HEAD_DEPTH = 2
REG_MAX = 16
STRIDES = (8, 16, 32)
TAPS = {"6": "stride8", "12": "stride16", "16": "stride32"}
TAP_CHANNELS = (40, 112, 480)
LOSS_WEIGHTS = {"quality_focal": 1.0, "giou": 2.0, "distribution_focal": 0.25}
PRIOR = 0.01
"""Initial class probability: the class bias is -log((1 - PRIOR) / PRIOR)."""


def separable(channels_in: int, channels_out: int, stride: int = 1) -> list[torch.nn.Module]:
    """3 x 3 depthwise (``stride``) then 1 x 1 pointwise, without normalisation."""
    return [
        torch.nn.Conv2d(
            channels_in, channels_in, 3, stride, padding=1, groups=channels_in, bias=False
        ),
        torch.nn.Conv2d(channels_in, channels_out, 1, bias=False),
    ]


def fuse_block(channels: int) -> torch.nn.Sequential:
    return torch.nn.Sequential(
        *separable(channels, channels), torch.nn.BatchNorm2d(channels), torch.nn.ReLU()
    )


class PanNeck(torch.nn.Module):
    """Path aggregation over three levels, ``channels`` wide (module docstring):
    top-down T_i = fuse(L_i + up(T_(i+1))), bottom-up N_i = fuse(T_i + down(N_(i-1)))."""

    def __init__(self, in_channels: tuple[int, ...], channels: int):
        super().__init__()
        self.lateral = torch.nn.ModuleList(
            torch.nn.Sequential(
                torch.nn.Conv2d(c, channels, 1, bias=False),
                torch.nn.BatchNorm2d(channels),
                torch.nn.ReLU(),
            )
            for c in in_channels
        )
        levels = len(in_channels)
        self.top_down = torch.nn.ModuleList(fuse_block(channels) for _ in range(levels - 1))
        self.down = torch.nn.ModuleList(
            torch.nn.Sequential(
                torch.nn.Conv2d(channels, channels, 3, 2, padding=1, groups=channels, bias=False),
                torch.nn.BatchNorm2d(channels),
            )
            for _ in range(levels - 1)
        )
        self.bottom_up = torch.nn.ModuleList(fuse_block(channels) for _ in range(levels - 1))

    def forward(self, features: list[torch.Tensor]) -> list[torch.Tensor]:
        lat = [layer(f) for layer, f in zip(self.lateral, features, strict=True)]
        top = [lat[-1]]
        for i in range(len(lat) - 2, -1, -1):
            up = F.interpolate(top[0], size=lat[i].shape[-2:], mode="nearest")
            top.insert(0, self.top_down[i](lat[i] + up))
        out = [top[0]]
        for i in range(1, len(top)):
            out.append(self.bottom_up[i - 1](top[i] + self.down[i - 1](out[-1])))
        return out


class Backbone(torch.nn.Module):
    """``body`` (the MobileNetV3 taps) and ``fpn`` (the neck): the parts
    :mod:`detservo.training.freeze` and the backbone transfer know."""

    def __init__(self, channels: int):
        super().__init__()
        norm = functools.partial(torch.nn.BatchNorm2d, eps=0.001, momentum=0.03)
        features = mobilenet_v3_large(weights=None, reduced_tail=True, norm_layer=norm).features
        self.body = IntermediateLayerGetter(features, TAPS)
        self.fpn = PanNeck(TAP_CHANNELS, channels)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        return self.fpn(list(self.body(x).values()))


def branch(channels: int, depth: int, outputs: int) -> torch.nn.Sequential:
    """``depth`` separable blocks (3 x 3 depthwise, 1 x 1 pointwise, BatchNorm, ReLU), then a
    1 x 1 output convolution of ``outputs`` channels."""
    layers: list[torch.nn.Module] = []
    for _ in range(depth):
        layers += [*separable(channels, channels), torch.nn.BatchNorm2d(channels), torch.nn.ReLU()]
    return torch.nn.Sequential(*layers, torch.nn.Conv2d(channels, outputs, 1))


class DecoupledHead(torch.nn.Module):
    """Per level a class branch and a box branch (:func:`branch`); their output layers
    start at class probability ``PRIOR`` and at the distributions' uniform logits."""

    def __init__(self, channels: int, num_classes: int, depth: int, levels: int, reg_max: int):
        super().__init__()
        self.classification = torch.nn.ModuleList(
            branch(channels, depth, num_classes) for _ in range(levels)
        )
        self.regression = torch.nn.ModuleList(
            branch(channels, depth, 4 * (reg_max + 1)) for _ in range(levels)
        )
        for cls, reg in zip(self.classification, self.regression, strict=True):
            torch.nn.init.normal_(cls[-1].weight, std=0.01)
            torch.nn.init.constant_(cls[-1].bias, -math.log((1 - PRIOR) / PRIOR))
            torch.nn.init.normal_(reg[-1].weight, std=0.01)
            torch.nn.init.zeros_(reg[-1].bias)

    def forward(self, levels: list[torch.Tensor]) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Per level (class logits (B, HW, C), edge logits (B, HW, 4 (R + 1)))."""
        out = []
        for cls_branch, reg_branch, x in zip(
            self.classification, self.regression, levels, strict=True
        ):
            cls = cls_branch(x).flatten(2).transpose(1, 2)
            reg = reg_branch(x).flatten(2).transpose(1, 2)
            out.append((cls, reg))
        return out


def level_points(height: int, width: int, stride: int, device=None, dtype=torch.float32):
    """(h w, 2) centres ((i + 0.5) s, (j + 0.5) s) of an h x w map of stride s, row-major."""
    ys = (torch.arange(height, device=device, dtype=dtype) + 0.5) * stride
    xs = (torch.arange(width, device=device, dtype=dtype) + 0.5) * stride
    yy, xx = torch.meshgrid(ys, xs, indexing="ij")
    return torch.stack([xx.reshape(-1), yy.reshape(-1)], dim=1)


class DflDetector(torch.nn.Module):
    """The detector of the module docstring; torchvision's detector interface:
    ``model(images, targets)`` -> losses in train mode, ``model(images)`` -> per image
    ``{"boxes", "labels", "scores"}`` in the images' pixels in eval mode."""

    def __init__(self, num_classes: int, min_size: int, max_size: int):
        super().__init__()
        self.transform = GeneralizedRCNNTransform(
            min_size, max_size, [0.5] * 3, [0.5] * 3, size_divisible=STRIDES[-1]
        )
        self.backbone = Backbone(NECK_CHANNELS)
        self.head = DecoupledHead(NECK_CHANNELS, num_classes - 1, HEAD_DEPTH, len(STRIDES), REG_MAX)
        self.reg_max = REG_MAX
        self.strides = STRIDES
        self.score_thresh = 0.05
        self.nms_thresh = 0.6
        self.topk_candidates = 1000
        self.detections_per_img = 100

    def _levels(self, x: torch.Tensor):
        """Per level (class logits, edge logits, points (HW, 2), stride)."""
        feats = self.backbone(x)
        out = []
        for (cls, reg), feat, stride in zip(self.head(feats), feats, self.strides, strict=True):
            pts = level_points(*feat.shape[-2:], stride, x.device, cls.dtype)
            out.append((cls, reg, pts, stride))
        return out

    def points_outputs(self, x: torch.Tensor):
        """The ``points-raw`` graph's body for a normalised, padded (1, 3, H, W) input:
        boxes (P, 4) in its pixels (not clipped), class probabilities (P, C), points per level."""
        boxes, scores, sizes = [], [], []
        for cls, reg, pts, stride in self._levels(x):
            dist = dfl_losses.expected_distances(reg[0], self.reg_max) * stride
            boxes.append(dfl_losses.distances_to_boxes(pts, dist))
            scores.append(cls[0].sigmoid())
            sizes.append(pts.shape[0])
        return torch.cat(boxes), torch.cat(scores), sizes

    def forward(self, images, targets=None):
        sizes = [img.shape[-2:] for img in images]
        batch, targets = self.transform(images, targets)
        levels = self._levels(batch.tensors)
        if self.training:
            return self.loss(levels, targets)
        detections = [
            self.postprocess_one(levels, b, batch.image_sizes[b]) for b in range(len(images))
        ]
        return self.transform.postprocess(detections, batch.image_sizes, sizes)

    def postprocess_one(self, levels, b: int, image_size) -> dict[str, torch.Tensor]:
        """Image ``b``'s detections (module docstring), labels 1 ... N."""
        h, w = image_size
        all_boxes, all_scores, all_labels = [], [], []
        for cls, reg, pts, stride in levels:
            scores = cls[b].sigmoid().flatten()
            keep = torch.nonzero(scores > self.score_thresh).flatten()
            k = min(self.topk_candidates, keep.numel())
            top = scores[keep].topk(k).indices
            keep = keep[top]
            point, label = keep // cls.shape[-1], keep % cls.shape[-1]
            dist = dfl_losses.expected_distances(reg[b, point], self.reg_max) * stride
            box = clip_boxes_to_image(dfl_losses.distances_to_boxes(pts[point], dist), (h, w))
            all_boxes.append(box)
            all_scores.append(scores[keep])
            all_labels.append(label)
        boxes, scores, labels = torch.cat(all_boxes), torch.cat(all_scores), torch.cat(all_labels)
        kept = batched_nms(boxes, scores, labels, self.nms_thresh)[: self.detections_per_img]
        return {"boxes": boxes[kept], "scores": scores[kept], "labels": labels[kept] + 1}

    def loss(self, levels, targets) -> dict[str, torch.Tensor]:
        """QFL, GIoU and DFL over the batch (module docstring), each divided by the sum
        of the soft class targets."""
        cls = torch.cat([lv[0] for lv in levels], 1)
        reg = torch.cat([lv[1] for lv in levels], 1)
        points = torch.cat([lv[2] for lv in levels])
        strides = torch.cat(
            [torch.full((lv[2].shape[0],), float(lv[3]), device=points.device) for lv in levels]
        )
        dist = dfl_losses.expected_distances(reg, self.reg_max) * strides[None, :, None]
        pred_boxes = dfl_losses.distances_to_boxes(points[None], dist)
        probs = cls.detach().sigmoid()
        quality_target = torch.zeros_like(cls)
        giou, dfl, norm = [], [], cls.new_zeros(())
        for b, target in enumerate(targets):
            a = assign(
                points,
                strides,
                probs[b],
                pred_boxes[b].detach(),
                target["boxes"],
                target["labels"] - 1,
                self.reg_max,
            )
            pos = torch.nonzero(a.positive).flatten()
            quality_target[b, pos, a.label[pos]] = a.quality[pos]
            weight = a.quality[pos]
            norm = norm + weight.sum()
            giou.append(
                generalized_box_iou_loss(pred_boxes[b, pos], a.box[pos], reduction="none") * weight
            )
            target_dist = dfl_losses.boxes_to_distances(points[pos], a.box[pos])
            target_dist = target_dist / strides[pos, None]
            dfl.append(
                dfl_losses.distribution_focal_loss(reg[b, pos], target_dist, self.reg_max).mean(1)
                * weight
            )
        norm = norm.clamp(min=1.0)
        w = LOSS_WEIGHTS
        return {
            "quality_focal": w["quality_focal"]
            * dfl_losses.quality_focal_loss(cls, quality_target).sum()
            / norm,
            "giou": w["giou"] * torch.cat(giou).sum() / norm,
            "distribution_focal": w["distribution_focal"] * torch.cat(dfl).sum() / norm,
        }


def dfl_mobilenet_v3_large_pan(num_classes: int, min_size: int, max_size: int) -> DflDetector:
    """A randomly initialised :class:`DflDetector` for ``num_classes`` classes (background
    included) whose resize takes the shorter image side to ``min_size`` (the longer at
    most to ``max_size``)."""
    return DflDetector(num_classes, min_size, max_size)
