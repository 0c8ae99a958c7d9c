"""Uniform draws in fixed ranges, many ranges from one `torch.rand` call: a captured step replays
two kernels per set of draws instead of three per range."""

from __future__ import annotations

from collections.abc import Sequence

import torch


class UniformColumns:
    """Draws [n, K] whose column k is uniform in `bounds[k]` = (low, high)."""

    def __init__(
        self, bounds: Sequence[tuple[float, float]], device: torch.device | str, generator: torch.Generator
    ):
        low, high = torch.tensor(bounds, dtype=torch.float32, device=device).reshape(-1, 2).unbind(1)
        self._low, self._span = low, high - low
        self._generator = generator

    def __call__(self, n: int) -> torch.Tensor:
        u = torch.rand(n, len(self._low), device=self._low.device, generator=self._generator)
        return torch.addcmul(self._low, u, self._span)  # low + (high − low) u
