"""Gymnasium's vector-env interface to our envs, for training code of one's own (CleanRL-style loops,
Stable-Baselines3 through `locomotion.gym.sb3`):

    envs = locomotion.gym.make_vec("go1-flat", num_envs=4096, device="cuda")   # torch in and out
    obs, info = envs.reset(seed=0)
    obs, reward, terminated, truncated, info = envs.step(actions)

Batched I/O: torch tensors on the env's device (`arrays="torch"`), or numpy arrays (`"numpy"`).
Observations are the task's `policy` group [N, d]; `info` holds its other groups by name (`critic`:
privileged terms for an asymmetric critic). Actions [N, nj] are unbounded: q* = q_default +
action_scale · a. Rewards [N] float32; `terminated` (a fall: do not bootstrap) and `truncated` (the
time limit, or a faulted world that was reset: bootstrap) [N] bool stay apart.

Autoreset: same-step (`AutoresetMode.SAME_STEP`). An env that ends in a step starts its next episode
within that step, on the device, and the observation returned is the next episode's first. Its
last is in `info`, batched: `info["final_obs"]` [N, d] holds, for the envs that ended (marked by
`info["_final_obs"]` [N]), their episodes' last observation, without noise and before the step's
command update (a faulted world's: the step's first, its state not being finite), and for the
others the observation returned, so that every row is the one to bootstrap from.
`info["final_info"]` holds the other groups' the same way, marked by `info["_final_info"]`.
`reset(seed=s)` reseeds the env's generator and starts new episodes everywhere. The step runs
eagerly (`train` replays it from CUDA graphs instead).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Literal

import numpy as np
import torch

from locomotion.config import load_task
from locomotion.env.env import LocomotionEnv
from locomotion.env.terms import check_terms
from locomotion.errors import UserInputError

try:
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode, VectorEnv
    from gymnasium.vector.utils import batch_space
except ImportError as e:  # the optional extra
    raise ImportError("locomotion.gym needs gymnasium: pip install 'locomotion[gym]'") from e

ARRAYS = ("torch", "numpy")


class LocomotionVectorEnv(VectorEnv):
    """A `gymnasium.vector.VectorEnv` over a `LocomotionEnv` (`env`), as the module describes."""

    def __init__(self, env: LocomotionEnv, arrays: Literal["torch", "numpy"] = "torch"):
        if arrays not in ARRAYS:
            raise UserInputError(f"Unknown arrays {arrays!r}. Valid arrays are: {list(ARRAYS)}")
        self.env, self.arrays = env, arrays
        env.final_observations = True  # for info["final_obs"]; peeking leaves the env's random stream alone
        self.metadata = {"autoreset_mode": AutoresetMode.SAME_STEP}
        self.num_envs, self.device = env.num_envs, env.device
        obs_dim = env.obs["policy"].shape[1]
        self.single_observation_space = gym.spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
        self.single_action_space = gym.spaces.Box(-np.inf, np.inf, (env.num_actions,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        super().reset(seed=seed)  # seeds the spaces' numpy generator
        if seed is not None:
            self.env.generator.manual_seed(seed)
        obs = self.env.reset()
        return self._out(obs["policy"]), self._info(obs)

    def step(self, actions: Any) -> tuple[Any, Any, Any, Any, dict]:
        result = self.env.step(torch.as_tensor(actions, dtype=torch.float32, device=self.device))
        obs, reward, terminated, truncated = (
            self._out(x) for x in (result.obs["policy"], result.reward, result.terminated, result.truncated)
        )
        ended = result.terminated | result.truncated
        last = self.env.final_obs
        assert last is not None, "set in __init__: final_observations"
        groups = self.env.cfg.observations
        final = {group: torch.where(ended[:, None], last[group], result.obs[group]) for group in groups}
        final_info = {"final_obs": self._out(final["policy"]), "_final_obs": self._out(ended)}
        final_info |= {"final_info": self._info(final), "_final_info": self._out(ended.clone())}
        return obs, reward, terminated, truncated, self._info(result.obs) | final_info

    def _out(self, x: torch.Tensor) -> Any:
        return x.cpu().numpy() if self.arrays == "numpy" else x

    def _info(self, obs: Any) -> dict[str, Any]:
        return {group: self._out(value) for group, value in obs.items() if group != "policy"}


def make_vec(
    env_id: str,
    num_envs: int,
    device: str | None = None,
    seed: int = 0,
    arrays: Literal["torch", "numpy"] = "torch",
    overrides: Sequence[str] = (),
) -> LocomotionVectorEnv:
    """`num_envs` envs of the task `env_id` (a bundled task's name, e.g. `go1-flat`, or a task file's
    path) on `device` (default: cuda when present), with `key=value` overrides as `--set` takes them.
    An unknown task, key or value raises `UserInputError` naming it."""
    task = load_task(env_id, tuple(overrides))
    check_terms(task)
    return LocomotionVectorEnv(LocomotionEnv(task, num_envs, device=device, seed=seed), arrays)
