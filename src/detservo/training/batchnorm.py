"""Precise BatchNorm: re-estimate the running statistics before evaluating.

During training BatchNorm normalises with each batch's mean and variance and keeps
exponential running averages for inference (torchvision's SSDlite uses momentum
0.03, so after s steps a fraction 0.97^s of the initial statistics (mean 0,
variance 1) is still in them). Early in a run, or with the small batches a CPU
allows, those running averages lag far behind the statistics the weights were
trained with, and the model in eval mode can be useless although its training
loss is low. Before each validation the statistics of every trainable BatchNorm
layer are therefore reset and re-estimated as the plain average over a number of
training batches (momentum None: running = mean over batches), the "precise BN"
of Wu and Johnson (2021) and Detectron2. Frozen layers keep theirs.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch

from detservo.training.freeze import batchnorm_layers, train_mode


def trainable_batchnorms(
    model: torch.nn.Module, frozen: list[torch.nn.Module]
) -> list[torch.nn.Module]:
    frozen_ids = {id(m) for f in frozen for m in f.modules()}
    return [m for m in batchnorm_layers(model) if id(m) not in frozen_ids]


@torch.no_grad()
def recalibrate_batchnorm(
    model: torch.nn.Module,
    batches: Iterable,
    frozen: list[torch.nn.Module],
    device: torch.device,
    max_batches: int,
) -> int:
    """Re-estimate trainable BatchNorm statistics from up to ``max_batches`` (images, targets)
    batches; returns the number of batches used (0: nothing to do)."""
    layers = trainable_batchnorms(model, frozen)
    if not layers or max_batches <= 0:
        return 0
    momenta = [m.momentum for m in layers]
    for m in layers:
        m.reset_running_stats()
        m.momentum = None  # cumulative average over the batches below
    was_training = model.training
    train_mode(model, frozen)
    used = 0
    try:
        for images, targets, _ in batches:
            if used >= max_batches:
                break
            if len(images) < 2:  # BatchNorm needs two values per channel at 1 x 1 maps
                continue
            model(
                [im.to(device) for im in images],
                [{k: v.to(device) for k, v in t.items()} for t in targets],
            )
            used += 1
    finally:
        for m, momentum in zip(layers, momenta, strict=True):
            m.momentum = momentum
        model.train(was_training)
    return used
