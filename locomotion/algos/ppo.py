"""PPO: rsl_rl's algorithm with a storage and optimizer that suit a captured rollout step, and the
rsl_rl configuration built from a task's typed `PPOConfig`."""

from __future__ import annotations

import itertools
from typing import Any

import rsl_rl.algorithms
import torch
from rsl_rl.models import MLPModel
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict
from torch import nn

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
        "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": ppo.init_noise_std},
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


class PPO(rsl_rl.algorithms.PPO):
    """rsl_rl's PPO, unchanged in what it computes, made replayable and quicker around it:

    - its storage is a `RolloutBuffer`, so that `act` + `process_env_step` replay from a CUDA graph;
    - after each update, the buffers rsl_rl rebinds (its observation normalizer's std) are copied
      back into the tensors that a captured rollout step reads;
    - on CUDA, Adam is fused: one kernel per step instead of one per parameter group operation.
    """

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
        if self.device.startswith("cuda"):
            params = itertools.chain(self.actor.parameters(), self.critic.parameters())
            self.optimizer = torch.optim.Adam(params, lr=self.learning_rate, fused=True)

    def update(self) -> dict[str, float]:
        buffers = [
            (module, name, buffer)
            for module in self._buffer_owners()
            for name, buffer in module._buffers.items()
            if buffer is not None
        ]
        losses = super().update()
        for module, name, buffer in buffers:
            rebound = module._buffers[name]
            if rebound is not None and rebound is not buffer:  # keep it where a graph reads it
                buffer.copy_(rebound)
                module._buffers[name] = buffer
        return losses

    def load(self, loaded_dict: dict, load_cfg: dict | None, strict: bool) -> bool:
        resumed = super().load(loaded_dict, load_cfg, strict)
        for group in self.optimizer.param_groups:  # a checkpoint's settings would turn fusing off
            group["fused"] = self.device.startswith("cuda")
        return resumed

    def _buffer_owners(self) -> list[nn.Module]:
        return [m for model in (self.actor, self.critic) for m in model.modules()]
