"""One tier's backbone into the other: SSDlite's MobileNetV3 as the R-CNN family's FPN body.

Both tiers run torchvision's MobileNetV3-Large feature stack ``F = f_16 ... f_1 f_0``
(``f_i`` the i-th block of ``mobilenet_v3_large().features``); they cut and name it
differently.

- SSDlite (``backbone.features``) splits it inside the C4 block ``f_c`` (the last
  stride-2 block, c = 13 for the large model), after its 1 x 1 expansion ``e_c``:
  ``features.0 = (f_0, ..., f_{c-1}, e_c)`` and
  ``features.1 = (f_c without e_c, f_{c+1}, ..., f_16)``.
- The MobileNetV3 FPN detectors (``backbone.body``, an ``IntermediateLayerGetter``)
  keep the blocks whole: ``body.i = f_i``.

So ``features.0.j -> body.j`` for j < c, ``features.0.c -> body.c.block.0``,
``features.1.0.k -> body.c.block.k`` (k >= 1) and ``features.1.m -> body.(c + m)`` for
m >= 1. The renamed tensors that also fit by shape are copied. Without ImageNet weights
torchvision builds SSDlite with a halved tail (``reduced_tail``: C5 has 80 channels, not
160), so from the C4 block's projection on the shapes differ and those layers stay
freshly initialised; everything before, the first ``c`` blocks and the C4 expansion,
depthwise and squeeze-excite layers, computes exactly what it computed in SSDlite.

The two builders give BatchNorm different epsilons (SSDlite ``e_s = 0.001``, the R-CNN
body torchvision's default ``e_r = 1e-5``), so the running variance is carried as
``v + e_s - e_r``: then ``g (x - m) / sqrt(v' + e_r) + b`` is the source's layer exactly.
"""

from __future__ import annotations

import re

import torch

_SSD_FEATURE = re.compile(r"^backbone\.features\.([01])\.(\d+)\.(.+)$")


def has_fpn_body(model: torch.nn.Module) -> bool:
    backbone = getattr(model, "backbone", None)
    return hasattr(backbone, "body") and hasattr(backbone, "fpn")


SSDLITE_BN_EPS = 0.001
"""The epsilon of every BatchNorm in torchvision's ``ssdlite320_mobilenet_v3_large``."""


def ssdlite_backbone_as_fpn_body(
    state: dict[str, torch.Tensor], model: torch.nn.Module
) -> dict[str, torch.Tensor]:
    """SSDlite's ``backbone.features.*`` tensors renamed to ``model``'s ``backbone.body.*``
    (see module), running variances shifted to ``model``'s BatchNorm epsilon.

    Only backbone tensors are returned: SSDlite's extra layers and head have no
    counterpart in an R-CNN. A state without SSDlite's backbone gives ``{}``.
    """
    first_part = [int(m[2]) for k in state if (m := _SSD_FEATURE.match(k)) and m[1] == "0"]
    if not first_part:
        return {}
    c4 = max(first_part)
    renamed = {}
    for key, tensor in state.items():
        match = _SSD_FEATURE.match(key)
        if match is None:
            continue
        part, index, rest = match[1], int(match[2]), match[3]
        if part == "0":
            target = f"{index}.{rest}" if index < c4 else f"{c4}.block.0.{rest}"
        elif index == 0:  # a slice of the block's Sequential keeps its layers' names
            target = f"{c4}.block.{rest}"
        else:
            target = f"{c4 + index}.{rest}"
        renamed[f"backbone.body.{target}"] = tensor
    modules = dict(model.named_modules())
    for key in renamed:
        owner, _, leaf = key.rpartition(".")
        bn = modules.get(owner)
        if leaf == "running_var" and isinstance(bn, torch.nn.modules.batchnorm._BatchNorm):
            renamed[key] = renamed[key] + (SSDLITE_BN_EPS - bn.eps)
    return renamed
