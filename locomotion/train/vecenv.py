"""The thin adapter that lets rsl_rl drive a `LocomotionEnv`."""

from __future__ import annotations

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from locomotion.checked_dataclasses import to_dict
from locomotion.env.env import LocomotionEnv


class RslRlVecEnv(VecEnv):
    """rsl_rl's VecEnv over our env: dones = terminated | truncated, and extras["time_outs"] =
    truncated, so that PPO bootstraps from the value at the time limit and not at a fall. The env's
    logs are read once per iteration (`LocomotionEnv.read_log`), not passed per step."""

    def __init__(self, env: LocomotionEnv):
        self.env = env
        self.num_envs = env.num_envs
        self.num_actions = env.num_actions
        self.max_episode_length = env.max_episode_steps
        self.device = env.device
        self.cfg = to_dict(env.cfg)

    @property
    def episode_length_buf(self) -> torch.Tensor:
        return self.env.episode_length

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        # rsl_rl randomizes initial episode lengths by assigning this attribute.
        self.env.episode_length.copy_(value)

    def get_observations(self) -> TensorDict:
        return self.env.obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        result = self.env.step(actions)
        dones = result.terminated | result.truncated
        extras = {"time_outs": result.truncated}
        return result.obs, result.reward, dones, extras
