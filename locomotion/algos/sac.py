"""SAC (Haarnoja et al., 2018): a tanh-squashed Gaussian actor, clipped double-Q with the entropy
bonus, and a temperature α tuned automatically toward the target entropy H̄ = −|A|.

With n-step returns, γ in the equations stands for γⁿ (`Batch.discount`).
"""

from __future__ import annotations

import math
from typing import Any

import torch
import torch.nn.functional as F
from tensordict import TensorDict
from torch import nn

from locomotion.algos.common import OffPolicyAlgorithm
from locomotion.algos.replay_buffer import Batch
from locomotion.config import SACConfig


def squashed_gaussian(
    mean: torch.Tensor, log_std: torch.Tensor, eps: torch.Tensor, bound: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """Actions a [B, |A|] and log π(a|s) [B] from μ, log σ and the standard normal draw ε [B, |A|]."""
    # u = μ + σ ε
    u = mean + log_std.exp() * eps
    # log N(u; μ, σ) = −ε²/2 − log σ − log(2π)/2
    log_normal = -0.5 * eps.square() - log_std - 0.5 * math.log(2 * math.pi)
    # log |da/du| = log(bound (1 − tanh² u)) = log bound + 2 (log 2 − u − softplus(−2u))
    log_jacobian = math.log(bound) + 2 * (math.log(2.0) - u - F.softplus(-2 * u))
    # a = bound · tanh(u),  log π(a|s) = Σ_i [log N(u_i; μ_i, σ_i) − log |da_i/du_i|]
    return bound * torch.tanh(u), (log_normal - log_jacobian).sum(-1)


def soft_td_target(
    rewards: torch.Tensor,
    bootstrap: torch.Tensor,
    discount: torch.Tensor,
    next_q: torch.Tensor,
    next_log_prob: torch.Tensor,
    alpha: torch.Tensor,
) -> torch.Tensor:
    """y [B] from r, 1 − d and γ [B], the target critics' Q'_j(s', ã') [2, B] and log π(ã'|s') [B],
    where ã' is one sample that both terms share."""
    # y = r + γ(1 − d)(min_j Q'_j(s', ã') − α log π(ã'|s'))
    return rewards + discount * bootstrap * (next_q.min(0).values - alpha * next_log_prob)


def actor_loss(q: torch.Tensor, log_prob: torch.Tensor, alpha: torch.Tensor) -> torch.Tensor:
    """From Q_j(s, ã) [2, B] and log π(ã|s) [B] of reparameterized samples ã ~ π(·|s)."""
    # L(θ) = mean(α log π_θ(ã|s) − min_j Q_j(s, ã))
    return (alpha * log_prob - q.min(0).values).mean()


def temperature_loss(log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float) -> torch.Tensor:
    """α's loss from log π(ã|s) [B]: its gradient raises α while the entropy is below H̄."""
    # L(α) = −mean(α (log π(ã|s) + H̄))
    return -(log_alpha.exp() * (log_prob.detach() + target_entropy)).mean()


class Temperature(nn.Module):
    """α = exp(log α), learned in log space so that it stays positive."""

    def __init__(self, alpha: float):
        super().__init__()
        self.log_alpha = nn.Parameter(torch.tensor(math.log(alpha)))

    def forward(self) -> torch.Tensor:
        return self.log_alpha.exp()


class SAC(OffPolicyAlgorithm):
    actor_heads = 2  # μ and log σ per action

    def __init__(
        self,
        cfg: SACConfig,
        obs_dims: dict[str, int],
        num_actions: int,
        num_envs: int,
        critic_group: str,
        device: str,
    ):
        super().__init__(cfg, obs_dims, num_actions, num_envs, critic_group, device)
        self.log_std_range = cfg.log_std_range
        self.temperature = Temperature(cfg.init_temperature).to(device)
        self.temperature_optimizer = self.make_optimizer(
            torch.optim.Adam, self.temperature, cfg.temperature_learning_rate
        )
        # H̄ = −|A|, for the actions as scaled to ±action_bound (log π includes log bound), as CleanRL
        # does: with bound 2 that is −|A|(1 + log 2) in the unit box's terms, so less exploration
        self.target_entropy = -float(num_actions)

    def distribution(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """μ and log σ [B, |A|] of the pre-tanh Gaussian for flat `policy` observations [B, d]."""
        mean, raw_log_std = self.actor.outputs(obs).float().chunk(2, dim=1)
        low, high = self.log_std_range
        # log σ = low + (high − low)(tanh(x) + 1) / 2
        return mean, low + 0.5 * (high - low) * (torch.tanh(raw_log_std) + 1)

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """ã ~ π(·|s) for flat `policy` observations [B, d]: actions [B, |A|], log π(ã|s) [B]."""
        mean, log_std = self.distribution(obs)
        return squashed_gaussian(mean, log_std, torch.randn_like(mean), self.actor.bound)

    @torch.no_grad()
    def explore(self, obs: TensorDict, reset: torch.Tensor) -> torch.Tensor:
        return self.sample(obs["policy"])[0]

    def compute_target(self, batch: Batch) -> torch.Tensor:
        # One sample ã' ~ π(·|s') serves both the Q term and the entropy term.
        next_actions, next_log_prob = self.sample(batch.next_obs["policy"])
        next_q = self.critic_target(batch.next_obs[self.critic_group], next_actions)
        alpha = self.temperature().detach()
        return soft_td_target(batch.rewards, batch.bootstrap, batch.discount, next_q, next_log_prob, alpha)

    def compute_actor_loss(self, batch: Batch) -> tuple[torch.Tensor, torch.Tensor]:
        """The actor's loss and its samples' log π(ã|s) [B], which the temperature's loss reuses."""
        with self.autocast():
            actions, log_prob = self.sample(batch.obs["policy"])
            q = self.critic(batch.obs[self.critic_group], actions).float()
        return actor_loss(q, log_prob, self.temperature().detach()), log_prob.detach()

    def actor_step(self, batch: Batch) -> dict[str, torch.Tensor]:
        loss, log_prob = self.compute_actor_loss(batch)
        losses = {"Loss/actor": self.optimize(self.actor_optimizer, loss)}
        alpha_loss = temperature_loss(self.temperature.log_alpha, log_prob, self.target_entropy)
        losses["Loss/temperature"] = self.optimize(self.temperature_optimizer, alpha_loss)
        return losses | {"Policy/alpha": self.temperature().detach(), "Policy/entropy": -log_prob.mean()}

    def checkpointed(self) -> dict[str, Any]:
        return super().checkpointed() | {
            "temperature": self.temperature,
            "temperature_optimizer": self.temperature_optimizer,
        }
