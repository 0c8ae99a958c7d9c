"""PPO: rsl_rl's algorithm with a storage, optimizer and update that suit CUDA graphs, and the
rsl_rl configuration built from a task's typed `PPOConfig`."""

from __future__ import annotations

import itertools
from collections.abc import Callable
from typing import Any

import rsl_rl.algorithms
import rsl_rl.modules
import torch
from rsl_rl.models import MLPModel
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict
from torch import nn

from locomotion import distributed
from locomotion.algos.common import adam_settings, restore_adam_settings
from locomotion.config import PPOConfig, TaskConfig
from locomotion.errors import UserInputError


def obs_groups(task: TaskConfig) -> dict[str, list[str]]:
    """Actor reads `policy`; critic reads `critic` when the task has one (privileged), else `policy`."""
    return {"actor": ["policy"], "critic": ["critic" if "critic" in task.observations else "policy"]}


def actor_cfg(ppo: PPOConfig) -> dict[str, Any]:
    return {
        "class_name": "MLPModel",
        "hidden_dims": list(ppo.actor_hidden_dims),
        "activation": ppo.activation,
        "obs_normalization": ppo.obs_normalization,
        "distribution_cfg": {
            "class_name": f"{__name__}:GaussianDistribution",
            "init_std": ppo.init_noise_std,
        },
    }


def rsl_rl_cfg(task: TaskConfig) -> dict[str, Any]:
    """What rsl_rl's `PPO.construct_algorithm` reads of the dict `OnPolicyRunner` takes (the runner
    adds its own keys). rsl_rl mutates it, so build a fresh one per runner."""
    ppo = task.algo.ppo
    return {
        "num_steps_per_env": ppo.num_steps_per_env,
        "torch_compile_mode": "default" if ppo.compile else None,
        "obs_groups": obs_groups(task),
        "algorithm": {
            "class_name": "locomotion.algos.ppo:PPO",
            "num_learning_epochs": ppo.num_learning_epochs,
            "num_mini_batches": ppo.num_mini_batches,
            "clip_param": ppo.clip_param,
            "gamma": ppo.gamma,
            "lam": ppo.lam,
            "value_loss_coef": ppo.value_loss_coef,
            "entropy_coef": ppo.entropy_coef,
            "learning_rate": ppo.learning_rate,
            "max_grad_norm": ppo.max_grad_norm,
            "schedule": ppo.schedule,
            "desired_kl": ppo.desired_kl,
        },
        "actor": actor_cfg(ppo),
        "critic": {
            "class_name": "MLPModel",
            "hidden_dims": list(ppo.critic_hidden_dims),
            "activation": ppo.activation,
            "obs_normalization": ppo.obs_normalization,
        },
    }


class GaussianDistribution(rsl_rl.modules.GaussianDistribution):
    """rsl_rl's Gaussian policy distribution, sampled without a host sync: `torch.normal` first checks
    on the host that every std is >= 0 (a read of the device no CUDA graph may hold), then draws
    N(0, 1) in place and scales and shifts it, which is what `sample` does, draw for draw. The std is
    positive by construction (rsl_rl clamps it to at least 1e-6)."""

    def sample(self) -> torch.Tensor:
        with torch.no_grad():
            return torch.empty_like(self.mean).normal_().mul_(self.std).add_(self.mean)


class RolloutBuffer(RolloutStorage):
    """rsl_rl's rollout storage, but written at a position held on the device instead of a Python
    int, so that adding a transition can be replayed from a CUDA graph. Feed-forward models only."""

    distribution_params: tuple[torch.Tensor, ...] | None

    def __init__(self, like: RolloutStorage):
        super().__init__(
            like.training_type,
            like.num_envs,
            like.num_transitions_per_env,
            like.observations[0],
            like.actions_shape,
            like.device,
        )
        self.index = torch.zeros(1, dtype=torch.long, device=like.device)  # the next step to write

    def add_transition(self, transition: RolloutStorage.Transition) -> None:
        t = self.index
        assert transition.observations is not None and transition.distribution_params is not None
        for group, value in transition.observations.items():
            self.observations[group].index_copy_(0, t, value[None])
        rows = {
            "actions": transition.actions,
            "rewards": transition.rewards,
            "dones": transition.dones,
            "values": transition.values,
            "actions_log_prob": transition.actions_log_prob,
        }
        for name, value in rows.items():
            buffer = getattr(self, name)
            assert value is not None
            buffer.index_copy_(0, t, value.reshape(buffer.shape[1:])[None].to(buffer.dtype))
        if self.distribution_params is None:
            self.distribution_params = tuple(
                torch.zeros(self.num_transitions_per_env, *p.shape, device=self.device)
                for p in transition.distribution_params
            )
        for buffer, value in zip(self.distribution_params, transition.distribution_params, strict=True):
            buffer.index_copy_(0, t, value[None])
        self.index += 1

    def clear(self) -> None:
        super().clear()
        self.index.zero_()


def adapted_learning_rate(lr: torch.Tensor, kl: torch.Tensor, desired_kl: float) -> torch.Tensor:
    """rsl_rl's adaptive schedule, on the device: ÷1.5 (not below 1e-5) when the mean KL exceeds twice
    the desired one, ×1.5 (not above 1e-2) when it is positive and below half of it."""
    lower = (lr / 1.5).clamp(min=1e-5)
    higher = (lr * 1.5).clamp(max=1e-2)
    return torch.where(
        kl > 2.0 * desired_kl, lower, torch.where((kl < desired_kl / 2.0) & (kl > 0.0), higher, lr)
    )


class PPO(rsl_rl.algorithms.PPO):
    """rsl_rl's PPO, unchanged in what it computes, made replayable and quicker around it:

    - its storage is a `RolloutBuffer`, so that `act` + `process_env_step` replay from a CUDA graph;
    - its update takes the same mini-batch steps as rsl_rl's, but keeps the losses and the adaptive
      learning rate on the device, so that the training loop can replay each step from a CUDA graph
      (it sets `mini_batch_step`; a step is ~220 small kernels, which rsl_rl launches one by one and
      follows with 7 reads back to the host);
    - after each update, the buffers rsl_rl rebinds (its observation normalizer's std) are copied
      back into the tensors that a captured rollout step reads;
    - on CUDA, Adam is fused and capturable: a few kernels per step, its step count on the device.
    """

    learning_rate: float

    @staticmethod
    def check(settings: PPOConfig, num_envs: int) -> None:
        transitions = num_envs * settings.num_steps_per_env
        if settings.num_mini_batches > transitions:
            raise UserInputError(
                f"algo.ppo.num_mini_batches must be <= num_envs × num_steps_per_env = {transitions}, "
                f"got {settings.num_mini_batches}"
            )

    @classmethod
    def play_actor(
        cls, task: TaskConfig, settings: PPOConfig, obs: TensorDict, num_actions: int, weights: dict[str, Any]
    ) -> MLPModel:
        """rsl_rl's actor network, with its observation normalizer."""
        cfg = actor_cfg(settings)
        cfg.pop("class_name")
        actor = MLPModel(obs, obs_groups(task), "actor", num_actions, **cfg)
        actor.load_state_dict(weights)
        return actor

    def __init__(self, actor: MLPModel, critic: MLPModel, storage: RolloutStorage, **kwargs: Any):
        if actor.is_recurrent or critic.is_recurrent:
            raise UserInputError("recurrent actors and critics are not supported")
        super().__init__(actor, critic, RolloutBuffer(storage), **kwargs)
        if self.rnd or self.symmetry or self.normalize_advantage_per_mini_batch or self.use_mixed_precision:
            raise UserInputError(
                "RND, symmetry, per-mini-batch advantages and mixed precision are not supported"
            )
        self._lr = torch.tensor(self.learning_rate, device=self.device)  # the optimizer's, adapted in place
        params = itertools.chain(self.actor.parameters(), self.critic.parameters())
        self.optimizer = torch.optim.Adam(params, lr=self._lr, **adam_settings(self.device))
        transitions = self.storage.num_envs * self.storage.num_transitions_per_env
        self._mini_batch_size = transitions // self.num_mini_batches
        self._batch_indices = torch.zeros(self._mini_batch_size, dtype=torch.long, device=self.device)
        self._loss_sums = torch.zeros(3, device=self.device)  # value, surrogate, entropy
        self._rollout: TensorDict | None = None  # the storage, flat, where a captured step reads it
        self.mini_batch_step: Callable[[], None] = self._mini_batch_step  # or its replay from a graph

    def update(self) -> dict[str, float]:
        """rsl_rl's update: `num_learning_epochs` passes over one random order of the rollout in
        `num_mini_batches` steps, then the observation normalizers' update. Mean losses, read once."""
        buffers = [
            (module, name, buffer)
            for module in self._buffer_owners()
            for name, buffer in module._buffers.items()
            if buffer is not None
        ]
        rollout = self._flat_rollout()
        if self._rollout is None:
            self._rollout = rollout.clone()
        else:
            self._rollout.update_(rollout)
        order = torch.randperm(self.num_mini_batches * self._mini_batch_size, device=self.device)
        self._loss_sums.zero_()
        for _ in range(self.num_learning_epochs):
            for batch in order.view(self.num_mini_batches, self._mini_batch_size):
                self._batch_indices.copy_(batch)
                self.mini_batch_step()
        obs = self.storage.observations.flatten(0, 1)
        self.actor.update_normalization(obs)
        self.critic.update_normalization(obs)
        self.storage.clear()
        for module, name, buffer in buffers:
            rebound = module._buffers[name]
            if rebound is not None and rebound is not buffer:  # keep it where a graph reads it
                buffer.copy_(rebound)
                module._buffers[name] = buffer
        means = self._loss_sums / (self.num_learning_epochs * self.num_mini_batches)
        value, surrogate, entropy, self.learning_rate = torch.cat([means, self._lr[None]]).tolist()
        return {"value": value, "surrogate": surrogate, "entropy": entropy}

    def _flat_rollout(self) -> TensorDict:
        """The storage's fields a mini-batch reads, with steps and envs flattened into one dimension."""
        st = self.storage
        assert st.distribution_params is not None
        fields = {
            "observations": st.observations,
            "actions": st.actions,
            "values": st.values,
            "returns": st.returns,
            "advantages": st.advantages,  # compute_returns binds a new tensor every rollout
            "old_actions_log_prob": st.actions_log_prob,
        } | {f"old_distribution_params_{k}": p for k, p in enumerate(st.distribution_params)}
        return TensorDict(fields, batch_size=[st.num_transitions_per_env, st.num_envs]).flatten(0, 1)

    def _mini_batch_step(self) -> None:
        """One mini-batch step of rsl_rl's PPO (its surrogate, clipped value and entropy losses, its
        adaptive learning rate, per-network gradient clipping, Adam) on the rollout's rows
        `_batch_indices`, with nothing read back to the host."""
        assert self._rollout is not None
        batch = self._rollout[self._batch_indices]
        old_params = tuple(
            batch[f"old_distribution_params_{k}"] for k in range(len(self.storage.distribution_params))
        )
        self.actor(batch["observations"], stochastic_output=True)
        actions_log_prob = self.actor.get_output_log_prob(batch["actions"])
        values = self.critic(batch["observations"])
        entropy = self.actor.output_entropy.mean()
        if self.desired_kl is not None and self.schedule == "adaptive":
            with torch.no_grad():
                kl_mean = self.actor.get_kl_divergence(
                    old_params, self.actor.output_distribution_params
                ).mean()
                if self.is_multi_gpu:  # every rank adapts its rate alike
                    distributed.average(kl_mean)
                self._lr.copy_(adapted_learning_rate(self._lr, kl_mean, self.desired_kl))
        # the clipped surrogate: max(-A·r, -A·clip(r, 1 ± ε)), r = π(a|s) / π_old(a|s)
        ratio = torch.exp(actions_log_prob - batch["old_actions_log_prob"].squeeze())
        advantages = batch["advantages"].squeeze()
        clipped_ratio = ratio.clamp(1.0 - self.clip_param, 1.0 + self.clip_param)
        surrogate_loss = torch.max(-advantages * ratio, -advantages * clipped_ratio).mean()
        value_loss = (batch["returns"] - values).pow(2)
        if self.use_clipped_value_loss:  # V_old + clip(V - V_old, ±ε) against the return, the worse of both
            clipped = batch["values"] + (values - batch["values"]).clamp(-self.clip_param, self.clip_param)
            value_loss = torch.max(value_loss, (clipped - batch["returns"]).pow(2))
        value_loss = value_loss.mean()
        loss = surrogate_loss + self.value_loss_coef * value_loss - self.entropy_coef * entropy
        self.optimizer.zero_grad()
        loss.backward()
        if self.is_multi_gpu:
            self.reduce_parameters()
        nn.utils.clip_grad_norm_(self.actor.parameters(), self.max_grad_norm)
        nn.utils.clip_grad_norm_(self.critic.parameters(), self.max_grad_norm)
        self.optimizer.step()
        self._loss_sums += torch.stack([value_loss, surrogate_loss, entropy]).detach()

    def save(self) -> dict:
        saved = super().save()
        for group in saved["optimizer_state_dict"]["param_groups"]:  # a number in the file, as rsl_rl's
            group["lr"] = float(group["lr"])
        return saved

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        resumed = super().load(loaded_dict, load_cfg, strict)
        self.learning_rate = float(self.learning_rate)
        self._lr.fill_(self.learning_rate)
        for group in self.optimizer.param_groups:  # a checkpoint's settings would undo ours
            group["lr"] = self._lr
        restore_adam_settings(self.optimizer, self.device)
        return resumed

    def _buffer_owners(self) -> list[nn.Module]:
        return [m for model in (self.actor, self.critic) for m in model.modules()]
