"""Stable-Baselines3's `VecEnv` over our envs (the `sb3` extra):

    from stable_baselines3 import PPO
    from locomotion.gym import make_vec
    from locomotion.gym.sb3 import Sb3VecEnv

    PPO("MlpPolicy", Sb3VecEnv(make_vec("go1-flat", num_envs=64, device="cpu"))).learn(100_000)

SB3 steps with numpy arrays and one dict of infos per env; dones = terminated | truncated. SB3
needs finite action bounds, and clips its actions to them: ±`action_bound` (default 5, targets
within ±1.25 rad of the default pose at go1's action scale of 0.25). For a
done env, infos[i]["terminal_observation"] holds its episode's last observation (the vector env's
`final_obs`) and infos[i]["TimeLimit.truncated"] says whether it was a timeout, not a fall, so SB3
bootstraps a timeout from it and a fall not at all (a fall in a time limit's last step is a fall).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from locomotion.gym import LocomotionVectorEnv

try:
    from stable_baselines3.common.vec_env import VecEnv
except ImportError as e:  # the optional extra
    raise ImportError("locomotion.gym.sb3 needs stable-baselines3: pip install 'locomotion[sb3]'") from e


class Sb3VecEnv(VecEnv):
    """SB3's VecEnv over a `LocomotionVectorEnv` (any `arrays`; SB3 gets numpy)."""

    render_mode = None

    def __init__(self, venv: LocomotionVectorEnv, action_bound: float = 5.0):
        self.venv = venv
        actions = gym.spaces.Box(-action_bound, action_bound, venv.single_action_space.shape, np.float32)
        super().__init__(venv.num_envs, venv.single_observation_space, actions)
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        obs, _ = self.venv.reset(seed=self._seeds[0])  # one generator for every env: the first seed
        self._reset_seeds()
        return _numpy(obs)

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        *arrays, info = self.venv.step(self._actions)
        obs, reward, terminated, truncated = (_numpy(x) for x in arrays)
        final = _numpy(info["final_obs"])
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(terminated | truncated):
            timeout = bool(truncated[i] and not terminated[i])
            infos[i] = {"TimeLimit.truncated": timeout, "terminal_observation": final[i]}
        return obs, reward, terminated | truncated, infos

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [getattr(self, attr_name)] * len(list(self._get_indices(indices)))

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list:
        raise NotImplementedError("the envs are one batched simulator: there is no per-env method")

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [False] * len(list(self._get_indices(indices)))


def _numpy(x: Any) -> np.ndarray:
    return x.cpu().numpy() if hasattr(x, "cpu") else np.asarray(x)
