"""Numeric precision: fp32, or bf16 autocast (CPU with AMX, CUDA), or fp16 AMP on CUDA without bf16."""

from __future__ import annotations

import functools

import torch

from detservo.errors import DetservoError


@functools.cache
def cpu_has_amx() -> bool:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            return "amx_bf16" in f.read()
    except OSError:
        return False


def autocast_dtype(precision: str, device: torch.device) -> torch.dtype | None:
    """The autocast dtype for ``precision`` (fp32 | bf16 | auto) on ``device``; None = fp32."""
    if precision == "fp32":
        return None
    if precision == "bf16":
        return torch.bfloat16
    if precision == "auto":
        if device.type == "cuda":
            return torch.bfloat16 if torch.cuda.is_bf16_supported() else torch.float16
        return torch.bfloat16 if cpu_has_amx() else None
    raise DetservoError(f"precision must be fp32, bf16 or auto, not '{precision}'")
