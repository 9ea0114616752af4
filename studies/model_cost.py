"""Multiply-adds per frame of each detector design, by part (backbone, neck, head).

Every convolution's cost is counted with a forward hook on one frame at the design's
input: a Conv2d producing an output of N elements costs N * (C_in / groups) * k_h * k_w
multiply-adds, a Linear N * C_in (pooling, activations, normalisation and the box decoding
are not counted). The parts are :func:`detservo.training.freeze.parts`.

    python studies/model_cost.py
"""

from __future__ import annotations

import torch

from detservo.training.freeze import parts
from detservo.training.registry import build_model

DESIGNS = [
    ("ssdlite320_mobilenet_v3_large", 320, 320, 320),
    ("fcoslite_mobilenet_v3_large_fpn", 320, 427, 320),
    ("dfl_mobilenet_v3_large_pan", 320, 427, 320),
    ("dfl_mobilenet_v3_large_pan", 288, 384, 288),
    ("fcos_mobilenet_v3_large_fpn", 480, 640, 480),
]
"""(model, input_size, frame width, frame height): the frame the cost is counted on."""


def count(model: torch.nn.Module, width: int, height: int) -> dict[str, float]:
    """Giga multiply-adds per part for one ``width`` x ``height`` frame."""
    owner = {}
    for part, modules in parts(model).items():
        for m in modules:
            for sub in m.modules():
                owner[id(sub)] = part
    totals = dict.fromkeys(("backbone", "neck", "head"), 0.0)

    def hook(module, inputs, output):
        if isinstance(module, torch.nn.Conv2d):
            k = module.kernel_size[0] * module.kernel_size[1]
            macs = output.numel() * module.in_channels // module.groups * k
        else:
            macs = output.numel() * module.in_features
        totals[owner.get(id(module), "head")] += macs / 1e9

    handles = [
        m.register_forward_hook(hook)
        for m in model.modules()
        if isinstance(m, torch.nn.Conv2d | torch.nn.Linear)
    ]
    with torch.no_grad():
        model.eval()([torch.rand(3, height, width)])
    for h in handles:
        h.remove()
    return totals


def main() -> None:
    print("| model | input | backbone | neck | head | total (G multiply-adds) |")
    print("|---|---|---|---|---|---|")
    for name, size, width, height in DESIGNS:
        kwargs = {"anchor_scales": (0.03, 0.5)} if name.startswith("ssd") else {}
        model = build_model(name, 3, size, **kwargs)
        batch, _ = model.transform([torch.rand(3, height, width)])
        ph, pw = batch.tensors.shape[-2:]
        c = count(model, width, height)
        print(
            f"| {name} | {pw} x {ph} | {c['backbone']:.3f} | {c['neck']:.3f} | "
            f"{c['head']:.3f} | {sum(c.values()):.3f} |"
        )


if __name__ == "__main__":
    main()
