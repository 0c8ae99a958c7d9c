"""TD3 (Fujimoto et al., 2018) and DDPG (Lillicrap et al., 2016): a deterministic actor trained
through the critic, with TD3's three changes to DDPG as settings (`TD3Config`):

- `twin_critics`: clipped double-Q, y = r + γ(1 − d) min_j Q'_j(s', ã'); off: one critic, Q'(s', ã');
- `target_policy_smoothing`: ã' = clip(π'(s') + clip(ε, −c, c)); off: ã' = π'(s');
- `policy_delay` d: the actor and the targets update every d-th critic update; 1: every update.

DDPG (`--algo ddpg`) is all three off: y = r + γ(1 − d) Q'(s', π'(s')), as the TD3 paper's
re-tuned DDPG; like TD3 here, it explores as FastTD3 (Seo et al., 2025) does, with Gaussian noise
whose scale each env draws anew at every reset (not the original's Ornstein-Uhlenbeck noise).

`distributional` makes each critic FastTD3's C51 critic (Bellemare et al., 2017): Q_j(s, a) is a
distribution p_j over K returns z_1 < .. < z_K spaced evenly on [v_min, v_max], its value Σ_k p_jk z_k.
The target moves each atom of the target critic's distribution to r + γ(1 − d) z_k, clipped to the
support, and splits its mass between the two atoms around it (`categorical_projection`); with twin
critics, per transition the target critic of the lower value gives it (clipped double-Q). Each
critic is trained by cross-entropy toward that target, the actor by −mean of Q_1's value.

With n-step returns, γ in the equations stands for γⁿ (`Batch.discount`).
"""

from __future__ import annotations

from typing import Any

import torch
from tensordict import TensorDict
from torch import nn

from locomotion.algos.common import OffPolicyAlgorithm, frozen_copy
from locomotion.algos.replay_buffer import Batch
from locomotion.config import TD3Config


def smoothed_target_action(
    target_actions: torch.Tensor, noise: torch.Tensor, clip: float, bound: float
) -> torch.Tensor:
    """ã' [B, |A|] from the target actor's π'(s') [B, |A|] and the noise ε [B, |A|]."""
    # ã' = clip(π'(s') + clip(ε, −c, c), a_low, a_high)
    return (target_actions + noise.clamp(-clip, clip)).clamp(-bound, bound)


def td_target(
    rewards: torch.Tensor, bootstrap: torch.Tensor, discount: torch.Tensor, next_q: torch.Tensor
) -> torch.Tensor:
    """y [B] from r, 1 − d and γ [B], and the target critics' Q'_j(s', ã') [J, B] (J = 1: DDPG's)."""
    # y = r + γ(1 − d) min_j Q'_j(s', ã')   (one critic: y = r + γ(1 − d) Q'(s', ã'))
    return rewards + discount * bootstrap * next_q.min(0).values


def categorical_projection(
    probs: torch.Tensor,
    support: torch.Tensor,
    rewards: torch.Tensor,
    bootstrap: torch.Tensor,
    discount: torch.Tensor,
) -> torch.Tensor:
    """The target distribution [B, K] on `support` z [K] from the target critic's p [B, K] and r,
    1 − d and γ [B]: C51's projection of p moved to r + γ(1 − d) z."""
    num_atoms, v_min, v_max = len(support), support[0], support[-1]
    # T z_k = clip(r + γ(1 − d) z_k, v_min, v_max), at b_k = (T z_k − v_min) / Δz on the atoms' index
    moved = (rewards[:, None] + (discount * bootstrap)[:, None] * support).clamp(v_min, v_max)
    position = (moved - v_min) / (support[1] - support[0])
    below = position.floor()  # in 0 .. K − 1, T z_k being clipped
    above_share = position - below  # the mass of atom k going to ⌊b_k⌋ + 1 rather than ⌊b_k⌋
    above = (below + 1).clamp(max=num_atoms - 1)  # b_k = K − 1 has no atom above, and a share of 0
    target = torch.zeros_like(probs)
    target.scatter_add_(1, below.long(), probs * (1 - above_share))
    return target.scatter_add_(1, above.long(), probs * above_share)


def lower_valued(probs: torch.Tensor, support: torch.Tensor) -> torch.Tensor:
    """Per transition, the one of J distributions p_j [J, B, K] whose value Σ_k p_jk z_k is lowest: [B, K].
    Chosen before the projection (FastTD3 compares the projected ones); the two agree but where the
    projection clips atoms at the support's ends."""
    lowest = (probs * support).sum(-1).argmin(0)  # [B]
    return probs.gather(0, lowest[None, :, None].expand(1, *probs.shape[1:])).squeeze(0)


def distributional_critic_loss(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Every critic's cross-entropy toward the target distribution, from logits [J, B, K] and m [B, K]."""
    # L(φ) = Σ_j mean_b (−Σ_k m_k log p_jk)
    return -(target * logits.log_softmax(-1)).sum(-1).mean(1).sum()


def actor_loss(q1: torch.Tensor) -> torch.Tensor:
    """The deterministic policy gradient's loss, from Q_1(s, π(s)) [B] alone (DDPG's one critic)."""
    # L(θ) = −mean Q_1(s, π_θ(s))
    return -q1.mean()


class TD3(OffPolicyAlgorithm):
    def __init__(
        self,
        cfg: TD3Config,
        obs_dims: dict[str, int],
        num_actions: int,
        num_envs: int,
        critic_group: str,
        device: str,
    ):
        num_critics = 2 if cfg.twin_critics else 1
        atoms = cfg.num_atoms if cfg.distributional else 1
        super().__init__(cfg, obs_dims, num_actions, num_envs, critic_group, device, num_critics, atoms)
        # z [K], the returns of a distributional critic's atoms; None: the critics give one value
        self.support = (
            torch.linspace(*cfg.value_range, cfg.num_atoms, device=device) if cfg.distributional else None
        )
        self.policy_delay = cfg.policy_delay
        self.target_policy_smoothing = cfg.target_policy_smoothing
        self.actor_target = frozen_copy(self.actor)
        bound = cfg.action_bound
        self.exploration_std = tuple(s * bound for s in cfg.exploration_std)
        self.smoothing_std, self.smoothing_clip = cfg.smoothing_std * bound, cfg.smoothing_clip * bound
        self.noise_std = torch.zeros(num_envs, 1, device=device)  # σ_i of each env's exploration

    @torch.no_grad()
    def explore(self, obs: TensorDict, reset: torch.Tensor) -> torch.Tensor:
        low, high = self.exploration_std
        # σ_i ~ U(σ_min, σ_max), drawn anew whenever env i starts an episode
        fresh = low + (high - low) * torch.rand_like(self.noise_std)
        self.noise_std.copy_(torch.where(reset[:, None], fresh, self.noise_std))
        actions, bound = self.actor(obs["policy"]), self.actor.bound
        # a = clip(π(s) + σ_i ε, a_low, a_high),  ε ~ N(0, I)
        return (actions + self.noise_std * torch.randn_like(actions)).clamp(-bound, bound)

    def target_action(self, batch: Batch) -> torch.Tensor:
        """ã' [B, |A|], the target actor's action at s' (smoothed, when that is on)."""
        next_actions = self.actor_target(batch.next_obs["policy"])  # π'(s')
        if not self.target_policy_smoothing:
            return next_actions
        noise = self.smoothing_std * torch.randn_like(next_actions)  # ε ~ N(0, σ²)
        return smoothed_target_action(next_actions, noise, self.smoothing_clip, self.actor.bound)

    def compute_target(self, batch: Batch) -> torch.Tensor:
        next_q = self.critic_target(batch.next_obs[self.critic_group], self.target_action(batch))
        return td_target(batch.rewards, batch.bootstrap, batch.discount, next_q)

    def compute_critic_loss(self, batch: Batch) -> torch.Tensor:
        if self.support is None:
            return super().compute_critic_loss(batch)
        with torch.no_grad():
            with self.autocast():
                logits = self.critic_target(batch.next_obs[self.critic_group], self.target_action(batch))
            lowest = lower_valued(logits.float().softmax(-1), self.support)
            target = categorical_projection(
                lowest, self.support, batch.rewards, batch.bootstrap, batch.discount
            )
        with self.autocast():
            logits = self.critic(batch.obs[self.critic_group], batch.actions)
        return distributional_critic_loss(logits.float(), target)

    def compute_actor_loss(self, batch: Batch) -> torch.Tensor:
        with self.autocast():
            q1 = self.critic.q1(batch.obs[self.critic_group], self.actor(batch.obs["policy"])).float()
        if self.support is not None:  # Q_1 = Σ_k p_1k z_k
            q1 = (q1.softmax(-1) * self.support).sum(-1)
        return actor_loss(q1)

    def actor_step(self, batch: Batch) -> dict[str, torch.Tensor]:
        return {"Loss/actor": self.optimize(self.actor_optimizer, self.compute_actor_loss(batch))}

    def targets(self) -> list[tuple[nn.Module, nn.Module]]:
        return [*super().targets(), (self.actor, self.actor_target)]

    def checkpointed(self) -> dict[str, Any]:
        return super().checkpointed() | {"actor_target": self.actor_target}
