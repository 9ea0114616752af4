"""What is trained: ``head`` (detection layers only), ``head+neck``, or ``all``.

The parts of each torchvision family:

| family | backbone | neck | head |
|---|---|---|---|
| SSD / SSDlite | backbone.features | backbone.extra | head |
| Faster R-CNN | backbone.body | backbone.fpn | rpn, roi_heads |
| RetinaNet / FCOS | backbone.body | backbone.fpn | head |

Frozen parts get ``requires_grad = False`` and their BatchNorm layers are kept in
eval mode (running statistics frozen), also after ``model.train()``: call
:func:`train_mode` instead of ``model.train()``.
"""

from __future__ import annotations

import torch

from detservo.errors import DetservoError


def parts(model: torch.nn.Module) -> dict[str, list[torch.nn.Module]]:
    bb = model.backbone
    if hasattr(bb, "features") and hasattr(bb, "extra"):
        return {"backbone": [bb.features], "neck": [bb.extra], "head": [model.head]}
    if hasattr(bb, "body") and hasattr(bb, "fpn"):
        head = [model.rpn, model.roi_heads] if hasattr(model, "roi_heads") else [model.head]
        return {"backbone": [bb.body], "neck": [bb.fpn], "head": head}
    if hasattr(bb, "features"):  # SSD300 VGG: no separate neck
        return {
            "backbone": [bb.features],
            "neck": [m for n, m in bb.named_children() if n != "features"],
            "head": [model.head],
        }
    raise DetservoError(f"do not know the parts of {type(model).__name__}")


def batchnorm_layers(module: torch.nn.Module) -> list[torch.nn.Module]:
    """Every BatchNorm layer in ``module`` (itself included)."""
    return [m for m in module.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]


def frozen_modules(model: torch.nn.Module, mode: str) -> list[torch.nn.Module]:
    p = parts(model)
    if mode == "all":
        return []
    if mode == "head+neck":
        return p["backbone"]
    if mode == "head":
        return p["backbone"] + p["neck"]
    raise DetservoError(f"--train must be head, head+neck or all, not '{mode}'")


def apply_freeze(model: torch.nn.Module, mode: str) -> list[torch.nn.Module]:
    """Freeze per ``mode``; returns the frozen modules (for :func:`train_mode`)."""
    frozen = frozen_modules(model, mode)
    for m in frozen:
        for param in m.parameters():
            param.requires_grad_(False)
    return frozen


def train_mode(model: torch.nn.Module, frozen: list[torch.nn.Module]) -> None:
    """``model.train()``, but frozen parts' BatchNorm layers keep using their running stats."""
    model.train()
    for m in frozen:
        for bn in batchnorm_layers(m):
            bn.eval()
