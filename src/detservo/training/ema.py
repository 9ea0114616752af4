"""An exponential moving average of the weights, the model that is validated and exported.

After optimiser step t (t = 1, 2, ...) every floating-point tensor of the state dict
(parameters and BatchNorm statistics) is averaged:

    theta_ema <- d_t theta_ema + (1 - d_t) theta,    d_t = d (1 - exp(-t / tau))

with decay d (the average spans about 1 / (1 - d) steps) and a ramp of tau steps, so
that the first steps are not dominated by the initial weights (d_t ~ 0 at t = 1).
Integer tensors (BatchNorm's batch counters) are copied. The average smooths the
step-to-step noise of a small-batch, high-learning-rate run; it costs one copy of the
model and one multiply-add per tensor per step.
"""

from __future__ import annotations

import copy
import math

import torch


class WeightAverage:
    """The averaged copy ``self.model`` of a model, updated by :meth:`update`."""

    def __init__(self, model: torch.nn.Module, decay: float, ramp_steps: int):
        """``decay`` in (0, 1) and ``ramp_steps`` >= 1, as the recipe's ``ema`` checks them."""
        self.decay, self.ramp_steps = decay, ramp_steps
        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)

    def decay_at(self, step: int) -> float:
        """d_t = d (1 - exp(-t / tau)) after optimiser step ``step`` = t."""
        return self.decay * (1.0 - math.exp(-step / self.ramp_steps))

    @torch.no_grad()
    def update(self, model: torch.nn.Module, step: int) -> None:
        """Average ``model``'s current weights in, as after optimiser step ``step``."""
        d = self.decay_at(step)
        current = model.state_dict()
        for name, average in self.model.state_dict().items():
            value = current[name].detach()
            if average.is_floating_point():
                average.mul_(d).add_(value.to(average.dtype), alpha=1.0 - d)
            else:
                average.copy_(value)
