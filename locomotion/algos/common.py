"""What SAC, TD3 and DDPG share: networks, the observation normalizer, the Polyak update, the policy
that play and export run, and the skeleton of an update (critics, targets, optimizers, autocast,
compile, checkpoint state); and, with PPO, the optimizers' settings that CUDA graphs need."""

from __future__ import annotations

import copy
import itertools
from typing import TYPE_CHECKING, Any, TypedDict, cast

import torch
from tensordict import TensorDict
from torch import nn

from locomotion.algos.replay_buffer import Batch
from locomotion.config import OffPolicyConfig, TaskConfig
from locomotion.distributed import average_gradients, global_moments

ACTIVATIONS = {"relu": nn.ReLU, "elu": nn.ELU, "silu": nn.SiLU, "tanh": nn.Tanh}


def mlp(in_dim: int, hidden_dims: tuple[int, ...], out_dim: int, activation: str) -> nn.Sequential:
    """Linear layers with `activation` between them: [B, in_dim] -> [B, out_dim]."""
    dims = (in_dim, *hidden_dims)
    layers: list[nn.Module] = []
    for n_in, n_out in itertools.pairwise(dims):
        layers += [nn.Linear(n_in, n_out), ACTIVATIONS[activation]()]
    return nn.Sequential(*layers, nn.Linear(dims[-1], out_dim))


class Normalizer(nn.Module):
    """x̂ = (x − μ) / (σ + ε), with μ and σ² the mean and variance of every sample `update` has seen."""

    if TYPE_CHECKING:  # the buffers' types, for mypy only: TorchScript rejects these annotations
        mean: torch.Tensor
        var: torch.Tensor
        count: torch.Tensor

    def __init__(self, dim: int, eps: float = 1e-2):
        super().__init__()
        self.eps = eps
        self.register_buffer("mean", torch.zeros(dim))  # μ [dim]
        self.register_buffer("var", torch.ones(dim))  # σ² [dim]
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))  # samples seen

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / (self.var.sqrt() + self.eps)

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Merge a batch x [B, dim] (from every rank, when distributed) into the statistics (Chan et
        al.'s pairwise update)."""
        count, batch_mean, batch_var = global_moments(x)
        w = (count / (self.count + count)).float()  # the batch's share of all samples
        delta = batch_mean - self.mean
        self.mean += w * delta
        # σ² = (1 − w) σ²_old + w σ²_batch + w (1 − w) δ²
        self.var.copy_((1 - w) * self.var + w * batch_var + w * (1 - w) * delta.square())
        self.count += count


@torch.no_grad()
def polyak_update(online: nn.Module, target: nn.Module, tau: float) -> None:
    """Move `target` toward `online`; buffers (normalizer statistics) are copied, not averaged."""
    # θ' ← τ θ + (1 − τ) θ'
    torch._foreach_lerp_(list(target.parameters()), list(online.parameters()), tau)
    for target_buffer, buffer in zip(target.buffers(), online.buffers(), strict=True):
        target_buffer.copy_(buffer)


class AdamSettings(TypedDict):
    fused: bool
    capturable: bool


def adam_settings(device: str) -> AdamSettings:
    """Adam's (and AdamW's) settings on `device`: on CUDA fused (a few kernels per step) and
    capturable (its step count on the device, so that a CUDA graph can replay its step); elsewhere
    neither."""
    on_cuda = device.startswith("cuda")
    return AdamSettings(fused=on_cuda, capturable=on_cuda)


def restore_adam_settings(optimizer: torch.optim.Optimizer, device: str) -> None:
    """`adam_settings` again, after `optimizer` loaded a state: that brings the settings of the device
    it was saved on, and on CUDA each step count must be a float32 on its parameter's device."""
    settings = adam_settings(device)
    for group in optimizer.param_groups:
        group.update(**settings)
    if settings["capturable"]:
        for param, state in optimizer.state.items():
            state["step"] = state["step"].to(param.device, torch.float32)


def frozen_copy(module: nn.Module) -> nn.Module:
    """A target network: a copy of `module` that no optimizer sees."""
    return copy.deepcopy(module).requires_grad_(False)


def critic_loss(q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Every critic's squared TD error, from Q_j(s, a) [J, B] and the target y [B]."""
    # L(φ) = Σ_j mean (Q_j(s, a) − y)²
    return (q - target).square().mean(1).sum()


class TanhPolicy(nn.Module):
    """π(s) = bound · tanh(μ): the deterministic policy on flat `policy` observations [B, d] -> [B, |A|].

    μ is the first |A| of the MLP's outputs on normalized observations; SAC reads its log σ from the
    next |A| (`heads` = 2). This module is what ONNX and torch.export export: input `obs`, output
    `actions`.
    """

    def __init__(self, cfg: OffPolicyConfig, obs_dim: int, num_actions: int, heads: int):
        super().__init__()
        self.obs_dim, self.num_actions, self.bound = obs_dim, num_actions, cfg.action_bound
        self.normalizer = Normalizer(obs_dim) if cfg.obs_normalization else nn.Identity()
        self.net = mlp(obs_dim, cfg.actor_hidden_dims, heads * num_actions, cfg.activation)
        # A small last layer: the first actions stay near the default pose (FastTD3's init_scale).
        last = cast(nn.Linear, self.net[-1])
        nn.init.normal_(last.weight, std=0.01)
        nn.init.zeros_(last.bias)

    def outputs(self, obs: torch.Tensor) -> torch.Tensor:
        """The MLP's outputs [B, heads · |A|] on normalized observations [B, d]."""
        return self.net(self.normalizer(obs))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.bound * torch.tanh(self.outputs(obs)[:, : self.num_actions])

    def get_dummy_inputs(self) -> tuple[torch.Tensor]:
        return (torch.zeros(1, self.obs_dim),)


class PlayPolicy(nn.Module):
    """What play, eval and export run: observation groups -> deterministic actions [B, |A|], with
    `as_jit()` and `as_onnx()` on the flat `policy` group like rsl_rl's MLPModel."""

    def __init__(self, policy: TanhPolicy):
        super().__init__()
        self.policy = policy

    def forward(self, obs: TensorDict) -> torch.Tensor:
        return self.policy(obs["policy"])

    def as_jit(self) -> TanhPolicy:
        return copy.deepcopy(self.policy)

    def as_onnx(self, verbose: bool) -> TanhPolicy:
        return copy.deepcopy(self.policy)


class Critics(nn.Module):
    """Q_1(s, a) .. Q_J(s, a): J critics (two for clipped double-Q, one for DDPG) on normalized critic
    observations [B, d] and actions [B, |A|]. With `atoms` K > 1 each gives the logits [B, K] of a
    distribution over K returns instead of one value (TD3's `distributional`)."""

    def __init__(self, cfg: OffPolicyConfig, obs_dim: int, num_actions: int, count: int, atoms: int = 1):
        super().__init__()
        self.normalizer = Normalizer(obs_dim) if cfg.obs_normalization else nn.Identity()
        self.q = nn.ModuleList(
            mlp(obs_dim + num_actions, cfg.critic_hidden_dims, atoms, cfg.activation) for _ in range(count)
        )
        self.atoms = atoms

    def _head(self, q: nn.Module, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        out = q(torch.cat([self.normalizer(obs), actions], dim=1))
        return out.squeeze(1) if self.atoms == 1 else out

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q_1 .. Q_J, [J, B] (or their logits, [J, B, K])."""
        return torch.stack([self._head(q, obs, actions) for q in self.q])

    def q1(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Q_1 alone, [B] (or its logits, [B, K])."""
        return self._head(self.q[0], obs, actions)


class OffPolicyAlgorithm:
    """The skeleton SAC and TD3 (and so DDPG) fill in.

    One `update` is a critic step toward y = `compute_target(batch)`; every `policy_delay`-th one is
    followed by `actor_step` and the Polyak update of the targets. The actor reads the `policy`
    group; the `num_critics` critics read `critic_group` (privileged, when the task has a `critic`
    group).
    Subclasses set `actor_heads` and implement `explore`, `compute_target`, `compute_actor_loss`
    (compiled with `compute_critic_loss` when `compile` is on) and `actor_step`.
    """

    actor_heads = 1  # actor outputs per action dimension
    policy_delay = 1

    @staticmethod
    def check(settings: OffPolicyConfig, num_envs: int) -> None:
        """Nothing here depends on the number of envs: the config's own checks cover the settings."""

    @classmethod
    def play_actor(
        cls,
        task: TaskConfig,
        settings: OffPolicyConfig,
        obs: TensorDict,
        num_actions: int,
        weights: dict[str, Any],
    ) -> PlayPolicy:
        """The tanh-bounded actor on the flat `policy` group."""
        policy = TanhPolicy(settings, obs["policy"].shape[1], num_actions, cls.actor_heads)
        policy.load_state_dict(weights)
        return PlayPolicy(policy)

    def __init__(
        self,
        cfg: OffPolicyConfig,
        obs_dims: dict[str, int],
        num_actions: int,
        num_envs: int,
        critic_group: str,
        device: str,
        num_critics: int = 2,
        critic_atoms: int = 1,
    ):
        self.cfg, self.critic_group, self.device = cfg, critic_group, device
        self.actor = TanhPolicy(cfg, obs_dims["policy"], num_actions, self.actor_heads).to(device)
        critic = Critics(cfg, obs_dims[critic_group], num_actions, num_critics, critic_atoms)
        self.critic = critic.to(device)
        self.critic_target = frozen_copy(self.critic)
        adamw, decay = torch.optim.AdamW, cfg.weight_decay
        self.actor_optimizer = self.make_optimizer(adamw, self.actor, cfg.actor_learning_rate, decay)
        self.critic_optimizer = self.make_optimizer(adamw, self.critic, cfg.critic_learning_rate, decay)
        self.updates = 0  # critic updates so far
        if cfg.compile:  # the losses only: backward passes and optimizer steps are not compiled
            for name in ("compute_critic_loss", "compute_actor_loss"):
                setattr(self, name, torch.compile(getattr(self, name)))

    def make_optimizer(
        self, kind: type[torch.optim.Adam], module: nn.Module, lr: float, weight_decay: float = 0.0
    ) -> torch.optim.Optimizer:
        """An Adam (or AdamW, its subclass) over `module`, with `adam_settings`."""
        return kind(module.parameters(), lr=lr, weight_decay=weight_decay, **adam_settings(self.device))

    def autocast(self) -> torch.autocast:
        """bfloat16 autocast of the networks' forward passes, when `bf16` is on. Without its cache of
        cast weights, which a CUDA graph of the update could not keep."""
        device = torch.device(self.device).type
        return torch.autocast(device, torch.bfloat16, enabled=self.cfg.bf16, cache_enabled=False)

    @torch.no_grad()
    def observe(self, obs: TensorDict) -> None:
        """Add one step's observations (groups of [N, d]) to the normalizers' statistics."""
        if isinstance(self.actor.normalizer, Normalizer):  # not when obs_normalization is off
            self.actor.normalizer.update(obs["policy"])
        if isinstance(self.critic.normalizer, Normalizer):
            self.critic.normalizer.update(obs[self.critic_group])

    def explore(self, obs: TensorDict, reset: torch.Tensor) -> torch.Tensor:
        """Exploring actions [N, |A|] for observations of every env; `reset` [N] marks new episodes."""
        raise NotImplementedError

    def compute_target(self, batch: Batch) -> torch.Tensor:
        """y [B], the critics' regression target (called without gradients)."""
        raise NotImplementedError

    def compute_actor_loss(self, batch: Batch) -> Any:
        """The actor's loss (SAC's also returns the log π its temperature step reuses)."""
        raise NotImplementedError

    def actor_step(self, batch: Batch) -> dict[str, torch.Tensor]:
        """Update the actor (and SAC's temperature); returns the losses logged."""
        raise NotImplementedError

    def compute_critic_loss(self, batch: Batch) -> torch.Tensor:
        """Every critic's squared error against the target, on a batch."""
        with torch.no_grad(), self.autocast():
            target = self.compute_target(batch).float()
        with self.autocast():
            q = self.critic(batch.obs[self.critic_group], batch.actions).float()
        return critic_loss(q, target)

    def update(self, batch: Batch) -> dict[str, torch.Tensor]:
        """One gradient update; returns its losses and statistics (0-d tensors, namespaced keys)."""
        return self.update_step(batch, with_actor=self.count_update())

    def count_update(self) -> bool:
        """Count one more gradient update; whether it is one that steps the actor and the targets
        (every `policy_delay`-th)."""
        self.updates += 1
        return self.updates % self.policy_delay == 0

    def update_step(self, batch: Batch, with_actor: bool) -> dict[str, torch.Tensor]:
        """A critic step and, `with_actor`, the actor step and the Polyak update of the targets: one
        update without its counting, so that each of the two kinds can replay from a CUDA graph."""
        losses = {"Loss/critic": self.optimize(self.critic_optimizer, self.compute_critic_loss(batch))}
        if with_actor:
            losses |= self.actor_step(batch)
            for online, target in self.targets():
                polyak_update(online, target, self.cfg.tau)
        return losses

    def optimize(self, optimizer: torch.optim.Optimizer, loss: torch.Tensor) -> torch.Tensor:
        """One step of `optimizer` down `loss`, with gradients averaged over ranks and their norm
        clipped when `max_grad_norm` > 0.

        Gradients flow into the optimizer's parameters only: the actor's loss runs through the
        critic, whose weight gradients that step would otherwise compute and discard. They are zeroed
        in place, not freed, so that both CUDA graphs of an update (`update_step`) use the same ones.
        """
        params = [p for group in optimizer.param_groups for p in group["params"]]
        optimizer.zero_grad(set_to_none=False)
        loss.backward(inputs=params)
        average_gradients(params)  # across ranks, when distributed: every rank takes the same step
        if self.cfg.max_grad_norm > 0:
            nn.utils.clip_grad_norm_(params, self.cfg.max_grad_norm)
        optimizer.step()
        return loss.detach()

    def targets(self) -> list[tuple[nn.Module, nn.Module]]:
        """(online, target) pairs that the Polyak update moves together."""
        return [(self.critic, self.critic_target)]

    def checkpointed(self) -> dict[str, Any]:
        """What a checkpoint keeps to resume, as `<name>_state_dict`; play loads `actor` alone."""
        return {
            "actor": self.actor,
            "critic": self.critic,
            "critic_target": self.critic_target,
            "actor_optimizer": self.actor_optimizer,
            "critic_optimizer": self.critic_optimizer,
        }

    def checkpointed_modules(self) -> list[nn.Module]:
        """The networks (and temperature) among `checkpointed`, without the optimizers."""
        return [part for part in self.checkpointed().values() if isinstance(part, nn.Module)]

    def state_dict(self) -> dict[str, Any]:
        parts = self.checkpointed()
        return {f"{name}_state_dict": part.state_dict() for name, part in parts.items()} | {
            "updates": self.updates
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for name, part in self.checkpointed().items():
            part.load_state_dict(state[f"{name}_state_dict"])
            if isinstance(part, torch.optim.Optimizer):  # a checkpoint's settings are another device's
                restore_adam_settings(part, self.device)
        self.updates = state["updates"]
