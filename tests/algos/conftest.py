"""Hand-made batches and tiny networks for the algorithm tests."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from locomotion.algos.replay_buffer import Batch

OBS_DIMS = {"policy": 3, "critic": 4}
NUM_ACTIONS = 2
TINY = {"actor_hidden_dims": (8,), "critic_hidden_dims": (8,), "batch_size": 16}


def make_batch(size: int = 16, seed: int = 0) -> Batch:
    """Random transitions with the shapes of `OBS_DIMS` and `NUM_ACTIONS`."""
    g = torch.Generator().manual_seed(seed)

    def groups() -> dict[str, torch.Tensor]:
        return {name: torch.randn(size, d, generator=g) for name, d in OBS_DIMS.items()}

    return Batch(
        obs=groups(),
        actions=torch.rand(size, NUM_ACTIONS, generator=g) * 2 - 1,
        rewards=torch.randn(size, generator=g),
        bootstrap=torch.ones(size),
        discount=torch.full((size,), 0.9),
        next_obs=groups(),
    )


def two_transitions() -> Batch:
    """Two transitions with rewards (1, 0.5), γ 0.9, the second ending in a fall (1 − d = 0), and
    zero actions, for losses worked out by hand; observations random."""
    g = torch.Generator().manual_seed(0)

    def groups() -> dict[str, torch.Tensor]:
        return {name: torch.randn(2, d, generator=g) for name, d in OBS_DIMS.items()}

    return Batch(
        obs=groups(),
        actions=torch.zeros(2, NUM_ACTIONS),
        rewards=torch.tensor([1.0, 0.5]),
        bootstrap=torch.tensor([1.0, 0.0]),
        discount=torch.tensor([0.9, 0.9]),
        next_obs=groups(),
    )


@pytest.fixture
def batch() -> Batch:
    return make_batch()


class FixedCritics(nn.Module):
    """Critics whose Q_1 .. Q_J [J, B] are given, whatever the input."""

    def __init__(self, q: torch.Tensor):
        super().__init__()
        self.q = q

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.q
