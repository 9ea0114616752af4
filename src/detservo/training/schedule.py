"""The learning-rate schedule as a pure function of the optimiser step.

With peak rate lr, W warm-up steps, T total steps and step s (0-based):

- warm-up (s < W): lr * (f + (1 - f) * s / W), f = ``warmup_factor``;
- cosine: lr * (m + (1 - m) * (1 + cos(pi * (s - W) / (T - W))) / 2), m = ``min_lr_factor``;
- step: lr * gamma ** (number of milestones <= the current epoch).

Being a function of s alone, the schedule needs no state of its own to resume.
"""

from __future__ import annotations

import math

from detservo.training.recipe import ScheduleConfig


def learning_rate(
    step: int, total_steps: int, steps_per_epoch: int, lr: float, cfg: ScheduleConfig
) -> float:
    warmup = min(cfg.warmup_iters, max(total_steps - 1, 0))
    if step < warmup:
        return lr * (cfg.warmup_factor + (1 - cfg.warmup_factor) * step / warmup)
    if cfg.kind == "cosine":
        span = max(total_steps - warmup, 1)
        progress = min((step - warmup) / span, 1.0)
        return lr * (
            cfg.min_lr_factor + (1 - cfg.min_lr_factor) * 0.5 * (1 + math.cos(math.pi * progress))
        )
    epoch = step // max(steps_per_epoch, 1)
    return lr * cfg.gamma ** sum(1 for m in cfg.milestones if epoch >= m)
