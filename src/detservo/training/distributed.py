"""One process or many: the same training code under ``torchrun --nproc-per-node N``.

torchrun sets RANK, LOCAL_RANK and WORLD_SIZE; with WORLD_SIZE > 1 the process
group is started (NCCL on CUDA, gloo on the CPU), each rank reads its shard of the
data (DistributedSampler) and gradients are averaged by DistributedDataParallel.
Only rank 0 logs and writes files.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class Context:
    rank: int
    world_size: int
    device: torch.device

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def setup() -> Context:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    local = int(os.environ.get("LOCAL_RANK", "0"))
    if torch.cuda.is_available():
        device = torch.device("cuda", local)
        torch.cuda.set_device(device)
    else:
        device = torch.device("cpu")
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return Context(rank, world, device)


def teardown(ctx: Context) -> None:
    if ctx.distributed and dist.is_initialized():
        dist.destroy_process_group()


def mean_over_ranks(ctx: Context, values: list[float]) -> list[float]:
    """Average numbers over all ranks (identity in a single process)."""
    if not ctx.distributed:
        return values
    t = torch.tensor(
        values, dtype=torch.float64, device=ctx.device if ctx.device.type == "cuda" else "cpu"
    )
    dist.all_reduce(t)
    return (t / ctx.world_size).tolist()


def sync_buffers(ctx: Context, model: torch.nn.Module) -> None:
    """Copy rank 0's buffers (BatchNorm running statistics) to every rank.

    DDP broadcasts buffers at the start of each forward pass, so after the last step
    each rank holds the statistics of its own last batch; this makes them agree."""
    if ctx.distributed:
        for buffer in model.buffers():
            dist.broadcast(buffer, src=0)


def barrier(ctx: Context) -> None:
    if ctx.distributed:
        dist.barrier()
