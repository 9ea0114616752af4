"""FCOS on SSDlite's MobileNetV3-Large: an anchor-free head with a stride-8 level.

torchvision ships FCOS on ResNet-50 only. This builder puts its ``FCOS`` class on the
backbone the fast tier already trains, so that an SSDlite export gives every backbone
tensor (:mod:`detservo.training.backbone_transfer`):

- **Body**: ``mobilenet_v3_large(reduced_tail=True)`` with SSDlite's BatchNorm
  (epsilon 0.001, momentum 0.03). Taps after block 6 (stride 8, 40 channels), block 12
  (stride 16, 112) and block 16 (stride 32, 480).
- **Neck**: a feature pyramid of ``FPN_CHANNELS`` channels on the three taps, plus a
  max-pooled level at stride 64: levels P3-P6.
- **Head**: torchvision's ``FCOSHead`` with ``HEAD_CONVS`` 3 x 3 convolutions (GroupNorm,
  ReLU) in each of its class and box towers, shared across levels. At a point (x, y) of
  level l it predicts class logits, the distances (l, t, r, b) to the box's edges and a
  centre-ness logit; torchvision's loss is the sigmoid focal loss on the classes, GIoU on
  the box and binary cross-entropy on the centre-ness
  ``sqrt(min(l, r) / max(l, r) * min(t, b) / max(t, b))``.
- **Assignment** (torchvision's): a point of level l, stride s_l, trains on a box when it
  lies inside the box, within 1.5 s_l of its centre, and the box's largest point-to-edge
  distance is in [4 s_l, 8 s_l] (the first level from 0, the last to infinity).
- **Input**: the frame's shorter side resized to ``input_size`` keeping its aspect (a
  640 x 480 frame at 320 becomes 427 x 320: no squash), normalised as SSDlite does,
  (x - 0.5) / 0.5, and zero-padded to a multiple of 64 px.

``fcoslite_mobilenet_v3_large_fpn`` is the same detector with separable towers
(:func:`separable_tower`), for a fast tier's budget.

The channel width and the tower depth are fixed: at 64 channels and two convolutions per
tower the whole detector (1.9 M parameters) ran in torch at 0.8 times SSDlite 320's speed
on a 640 x 480 frame (2 threads, random weights, one timing); 96 channels at 0.77 times
its own speed, four convolutions at 0.75.
"""

from __future__ import annotations

import functools

import torch
from torchvision.models import mobilenet_v3_large
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.backbone_utils import BackboneWithFPN
from torchvision.models.detection.fcos import FCOS, FCOSHead
from torchvision.ops.feature_pyramid_network import LastLevelMaxPool

NAME = "fcos_mobilenet_v3_large_fpn"
LITE_NAME = "fcoslite_mobilenet_v3_large_fpn"
FPN_CHANNELS = 64
HEAD_CONVS = 2
TAPS = {"6": "stride8", "12": "stride16", "16": "stride32"}
"""Body block -> pyramid input: the last block at strides 8, 16 and 32."""
TAP_CHANNELS = [40, 112, 480]
STRIDES = (8, 16, 32, 64)
SSDLITE_MEAN_STD = ([0.5, 0.5, 0.5], [0.5, 0.5, 0.5])


def separable_tower(channels: int, depth: int) -> torch.nn.Sequential:
    """``depth`` times: 3 x 3 depthwise convolution, 1 x 1 pointwise, GroupNorm, ReLU.
    Per point and layer c (9 + c) multiply-adds against the dense tower's 9 c^2."""
    layers: list[torch.nn.Module] = []
    for _ in range(depth):
        layers += [
            torch.nn.Conv2d(channels, channels, 3, padding=1, groups=channels, bias=False),
            torch.nn.Conv2d(channels, channels, 1),
            torch.nn.GroupNorm(32, channels),
            torch.nn.ReLU(),
        ]
    for layer in layers:
        if isinstance(layer, torch.nn.Conv2d):
            torch.nn.init.normal_(layer.weight, std=0.01)
            if layer.bias is not None:
                torch.nn.init.zeros_(layer.bias)
    return torch.nn.Sequential(*layers)


def fcoslite_mobilenet_v3_large_fpn(num_classes: int, min_size: int, max_size: int) -> FCOS:
    """:func:`fcos_mobilenet_v3_large_fpn` with separable towers (:func:`separable_tower`)."""
    model = fcos_mobilenet_v3_large_fpn(num_classes, min_size, max_size)
    model.head.classification_head.conv = separable_tower(FPN_CHANNELS, HEAD_CONVS)
    model.head.regression_head.conv = separable_tower(FPN_CHANNELS, HEAD_CONVS)
    return model


def fcos_mobilenet_v3_large_fpn(num_classes: int, min_size: int, max_size: int) -> FCOS:
    """A randomly initialised FCOS for ``num_classes`` classes (background included, as
    torchvision counts them) whose resize takes the shorter image side to ``min_size``
    (the longer at most to ``max_size``)."""
    norm = functools.partial(torch.nn.BatchNorm2d, eps=0.001, momentum=0.03)
    features = mobilenet_v3_large(weights=None, reduced_tail=True, norm_layer=norm).features
    backbone = BackboneWithFPN(
        features, TAPS, TAP_CHANNELS, FPN_CHANNELS, extra_blocks=LastLevelMaxPool()
    )
    # one point per location: FCOS reads each "anchor" as a point of side s_l
    points = AnchorGenerator(tuple((s,) for s in STRIDES), ((1.0,),) * len(STRIDES))
    mean, std = SSDLITE_MEAN_STD
    model = FCOS(
        backbone,
        num_classes,
        min_size=min_size,
        max_size=max_size,
        image_mean=mean,
        image_std=std,
        anchor_generator=points,
        head=FCOSHead(FPN_CHANNELS, 1, num_classes, num_convs=HEAD_CONVS),
    )
    # torchvision places level l's points at the padded input's size // the map's size:
    # padding to a multiple of the coarsest stride makes that exactly s_l on every level
    model.transform.size_divisible = STRIDES[-1]
    return model
