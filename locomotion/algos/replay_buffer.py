"""The replay buffer: the last `capacity` steps of every env, held on the training device."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch


@dataclass
class Batch:
    """Transitions (s, a, R, s') drawn from the buffer; every tensor's first dim is the batch size B."""

    obs: dict[str, torch.Tensor]  # group -> s [B, d]
    actions: torch.Tensor  # a [B, |A|]
    rewards: torch.Tensor  # R = Σ_k γᵏ r_{t+k} over the window's steps, up to its first done [B]
    bootstrap: torch.Tensor  # 1 − d: 0 where the window ends in a termination, else 1 [B]
    discount: torch.Tensor  # γⁿ, with n the steps the window counts [B]
    next_obs: dict[str, torch.Tensor]  # group -> s', what the target bootstraps from [B, d]


class ReplayBuffer:
    """A ring of the last `capacity` steps of all `num_envs` envs, with n-step returns.

    Storage: observations [T, N, d] per group, actions [T, N, |A|], rewards, terminated and truncated
    [T, N]. Each observation is stored once: a transition's next observation is the next step's.

    Terminations and timeouts stay apart. A termination (a fall) ends the return without bootstrap.
    A timeout, or a faulted world (which the env also reports as truncated), bootstraps, but the env
    returns the next episode's first observation for a done env, not the ended episode's last one.
    The target then bootstraps from the timed-out step's own observation s_t, i.e. V(s_{t+1}) ≈ V(s_t),
    as rsl_rl's PPO does at timeouts. We chose this over having the env return the true final
    observation because that needs a second, side-effect-free pass of the observation terms before
    each reset (their history and noise live in the ObservationManager), and a faulted world has no
    finite final state to bootstrap from at all. It touches the (up to n) windows that hold each
    episode's timeout.
    """

    def __init__(
        self,
        capacity: int,
        num_envs: int,
        obs_dims: Mapping[str, int],
        num_actions: int,
        n_step: int,
        gamma: float,
        device: str,
    ):
        self.capacity, self.num_envs, self.n_step, self.device = capacity, num_envs, n_step, device
        self.discounts = gamma ** torch.arange(n_step + 1, device=device)  # γᵏ, k = 0..n
        self.obs = {g: torch.zeros(capacity, num_envs, d, device=device) for g, d in obs_dims.items()}
        self.actions = torch.zeros(capacity, num_envs, num_actions, device=device)
        self.rewards = torch.zeros(capacity, num_envs, device=device)
        self.terminated = torch.zeros(capacity, num_envs, dtype=torch.bool, device=device)
        self.truncated = torch.zeros_like(self.terminated)
        self.steps = 0  # steps added in all; the newest sits in slot (steps − 1) % capacity
        # steps % capacity and min(steps, capacity), on the device: where `write` stores and what
        # `sample` draws from, so that both can be replayed from CUDA graphs
        self._slot = torch.zeros(1, dtype=torch.long, device=device)
        self._held = torch.zeros(1, dtype=torch.long, device=device)

    @property
    def size(self) -> int:
        """The number of steps held, at most `capacity`."""
        return min(self.steps, self.capacity)

    def add(self, *step: Any) -> None:
        """`write(*step)`, then count the step."""
        self.write(*step)
        self.steps += 1

    def write(
        self,
        obs: Mapping[str, torch.Tensor],
        actions: torch.Tensor,
        rewards: torch.Tensor,
        terminated: torch.Tensor,
        truncated: torch.Tensor,
    ) -> None:
        """Store one step of every env: s_t (group -> [N, d]), a_t [N, |A|], r_t [N], and whether the
        step ended the episode by a termination or by a timeout ([N] bool each). It writes at a slot
        held on the device, so that it can be replayed from a CUDA graph, and leaves counting the
        step on the host (`steps += 1`) to the caller; `add` does both."""
        slot = self._slot
        for group, storage in self.obs.items():
            storage.index_copy_(0, slot, obs[group][None])
        self.actions.index_copy_(0, slot, actions[None])
        self.rewards.index_copy_(0, slot, rewards[None])
        self.terminated.index_copy_(0, slot, terminated[None])
        self.truncated.index_copy_(0, slot, truncated[None])
        self._slot.copy_((slot + 1) % self.capacity)
        self._held.copy_((self._held + 1).clamp(max=self.capacity))

    def sample(self, batch_size: int) -> Batch:
        """`batch_size` transitions, uniform over the envs and over the steps that can start a window.
        It reads the buffer's fill from the device, so that a CUDA graph of it draws from every step
        written since it was recorded."""
        assert self.size > self.n_step, "the caller waits for learning_starts > n_step steps"
        # The newest n steps cannot start a window: their successors are not stored yet. Of the
        # m = held − n that can, the offset ⌊u m⌋, u ~ U[0, 1), counts from the oldest held step
        # (u in float64: in float32 its 2²⁴ values would favour some offsets by up to m / 2²⁴).
        can_start = self._held - self.n_step
        offsets = (torch.rand(batch_size, dtype=torch.float64, device=self.device) * can_start).long()
        starts = (self._slot - self._held + offsets) % self.capacity
        envs = torch.randint(self.num_envs, (batch_size,), device=self.device)
        return self.gather(starts, envs)

    def gather(self, starts: torch.Tensor, envs: torch.Tensor) -> Batch:
        """The n-step transitions starting at ring slots `starts` [B] of envs `envs` [B]."""
        slots = (starts[:, None] + torch.arange(self.n_step, device=self.device)) % self.capacity  # [B, n]
        column = envs[:, None]
        terminated = self.terminated[slots, column]  # [B, n]
        done = terminated | self.truncated[slots, column]
        # A window counts its steps up to and including its first done.
        counted = done.cumsum(1) - done.long() == 0  # [B, n]
        # R = Σ_k γᵏ r_{t+k} over the counted steps
        rewards = (self.rewards[slots, column] * self.discounts[:-1] * counted).sum(1)
        last = counted.sum(1) - 1  # j, the window's last counted step [B]
        rows = torch.arange(len(starts), device=self.device)
        ended = done[rows, last]
        # s' = s_{t+j+1}; where step j ended the episode, s_{t+j} itself (see the class docstring)
        next_slots = (starts + last + 1 - ended.long()) % self.capacity
        return Batch(
            obs={g: storage[starts, envs] for g, storage in self.obs.items()},
            actions=self.actions[starts, envs],
            rewards=rewards,
            bootstrap=(~terminated[rows, last]).float(),
            discount=self.discounts[last + 1],
            next_obs={g: storage[next_slots, envs] for g, storage in self.obs.items()},
        )
