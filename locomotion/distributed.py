"""Training over several processes (GPUs, or CPU processes in tests) with torch.distributed.

`torchrun` (or `locomotion train --gpus K`, which starts it) sets WORLD_SIZE, RANK and LOCAL_RANK.
Each rank runs its own envs; gradients are averaged across ranks, so the networks stay identical.
Only rank 0 writes logs and checkpoints.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import nn


@dataclass(frozen=True)
class Ranks:
    world_size: int = 1
    rank: int = 0
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1


def ranks() -> Ranks:
    """This process's place, from the environment torchrun sets (one process when unset)."""
    return Ranks(
        int(os.getenv("WORLD_SIZE", "1")), int(os.getenv("RANK", "0")), int(os.getenv("LOCAL_RANK", "0"))
    )


def rank_device(device: str) -> str:
    """On CUDA each rank takes the GPU of its local rank."""
    return f"cuda:{ranks().local_rank}" if device.startswith("cuda") and ranks().distributed else device


def init_process_group(device: str) -> None:
    """Join the other ranks: NCCL between GPUs, gloo between CPU processes."""
    if ranks().distributed and not dist.is_initialized():
        if device.startswith("cuda"):
            torch.cuda.set_device(device)
        dist.init_process_group(backend="nccl" if device.startswith("cuda") else "gloo")


def active() -> bool:
    return dist.is_available() and dist.is_initialized() and dist.get_world_size() > 1


def average(value: torch.Tensor) -> None:
    """x ← (1/K) Σ_k x_k over the K ranks, in place."""
    if active():
        dist.all_reduce(value)
        value /= dist.get_world_size()


def average_gradients(parameters: Iterable[nn.Parameter]) -> None:
    """g ← (1/K) Σ_k g_k over the K ranks, in place."""
    if not active():
        return
    grads = [p.grad for p in parameters if p.grad is not None]
    if not grads:
        return
    flat = torch.cat([g.reshape(-1) for g in grads])
    average(flat)
    for g, chunk in zip(grads, torch.split(flat, [g.numel() for g in grads]), strict=True):
        g.copy_(chunk.view_as(g))


def broadcast_modules(modules: Iterable[nn.Module]) -> None:
    """Every rank takes rank 0's parameters and buffers."""
    if active():
        for module in modules:
            for tensor in module.state_dict().values():
                dist.broadcast(tensor, src=0)


def any_rank(flag: bool, device: str) -> bool:
    """True on every rank if it is true on any: ranks agree on when to stop."""
    if not active():
        return flag
    value = torch.tensor(float(flag), device=device)
    dist.all_reduce(value, op=dist.ReduceOp.MAX)
    return bool(value.item())


def global_moments(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Count, mean and (biased) variance over dim 0 of x [B, d] on every rank together."""
    count = x.new_full((), x.shape[0])  # a fill, not a copy from the host: capturable
    mean, var = x.mean(0), x.var(0, unbiased=False)
    if not active():
        return count, mean, var
    # pooled: μ = Σ nₖ μₖ / N,  σ² = Σ nₖ (σₖ² + (μₖ − μ)²) / N
    total = count.clone()
    dist.all_reduce(total)
    pooled_mean = mean * count
    dist.all_reduce(pooled_mean)
    pooled_mean /= total
    pooled_var = count * (var + (mean - pooled_mean).square())
    dist.all_reduce(pooled_var)
    return total, pooled_mean, pooled_var / total
