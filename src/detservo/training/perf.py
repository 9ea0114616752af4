"""Training benchmarks: images/s of one optimiser step, both tiers, fp32 and bf16.

Faster R-CNN is timed at torchvision's 512 RoIs per image for the box head and at the
accurate recipe's 128 (``roi_samples``).

Each row times full training steps (forward, loss, backward, SGD step) on a batch
of random 640 x 480 images with 3 boxes each, after 2 warm-up steps; the value is
batch / median step time over the repeats. Data loading is not included (the
augmentation rows show it runs several times faster). The epoch row is
4000 images / the measured rate, not a timed epoch.
"""

from __future__ import annotations

import torch

from detservo.perf import PerfRow, median_time
from detservo.training.freeze import apply_freeze, train_mode
from detservo.training.registry import build_model

TIERS = (
    ("ssdlite320_mobilenet_v3_large", 320, None, 8),
    ("ssdlite320_mobilenet_v3_large", 320, 427, 8),
    ("fcos_mobilenet_v3_large_fpn", 320, None, 8),
)
"""(model, input size, SSDlite input width or None, batch)."""


def _step_fn(
    name: str,
    size: int,
    width: int | None,
    batch: int,
    dtype: torch.dtype | None,
):
    torch.manual_seed(0)
    model = build_model(name, 3, size, input_width=width).to(memory_format=torch.channels_last)
    frozen = apply_freeze(model, "all")
    train_mode(model, frozen)
    opt = torch.optim.SGD(model.parameters(), lr=1e-3, momentum=0.9)
    images = [torch.rand(3, 480, 640) for _ in range(batch)]
    targets = [
        {
            "boxes": torch.tensor(
                [[50.0, 60, 150, 200], [300, 100, 360, 180], [400, 300, 600, 460]]
            ),
            "labels": torch.tensor([1, 2, 3]),
        }
        for _ in range(batch)
    ]

    def step():
        with torch.autocast("cpu", dtype=dtype, enabled=dtype is not None):
            loss = sum(model(images, targets).values())
        opt.zero_grad()
        loss.backward()
        opt.step()

    return step


def run(quick: bool = False) -> list[PerfRow]:
    threads = torch.get_num_threads()
    repeats = 2 if quick else 5
    rows = []
    tiers = TIERS[:1] if quick else TIERS
    for name, size, width, batch in tiers:
        for precision, dtype in (("fp32", None), ("bf16", torch.bfloat16)):
            step = _step_fn(name, size, width, batch, dtype)
            t = median_time(step, repeats=repeats, warmup=2)
            ips = batch / t
            label = f"{name} {precision}"
            label += f" {width}x{size}" if width is not None else ""
            if width is not None:
                shape = f"{width} x {size}"
            elif name.startswith("ssd"):
                shape = str(size)  # a square input
            else:
                shape = f"shorter side {size}"
            detail = (
                f"batch {batch} of 640x480, input {shape}, channels_last, median of {repeats} steps"
            )
            rows.append(
                PerfRow("training", f"train step {label}", ips, "images/s", threads, detail)
            )
            rows.append(
                PerfRow(
                    "training",
                    f"epoch of 4000 images {label}",
                    4000 / ips,
                    "s",
                    threads,
                    "4000 / the rate above",
                )
            )
    return rows
