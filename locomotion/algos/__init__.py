"""The algorithms `train` runs, one registry entry each: PPO (rsl_rl's, `ppo.py`), and SAC, TD3 and
DDPG for thousands of parallel envs (`sac.py`, `td3.py`; DDPG is TD3 with TD3's three changes off,
its `[algo.ddpg]` settings).

An entry names its settings table (`task.algo.<name>`) and that table's type, the loop of
`locomotion.train` that drives it and the class that implements it. The class checks its settings,
updates, holds the state its checkpoints keep, and rebuilds its actor for play and export
(`Implementation`). Entries import nothing heavy: the class loads when a run or a policy needs it,
so `--help` stays quick.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal, Protocol, cast

from locomotion.config import PPOConfig, SACConfig, TaskConfig, TD3Config
from locomotion.errors import unknown_name

if TYPE_CHECKING:
    from tensordict import TensorDict
    from torch import nn


class Implementation(Protocol):
    """What `train`, play and export ask of an algorithm's class."""

    @staticmethod
    def check(settings: Any, num_envs: int) -> None:
        """Raise UserInputError for settings that cannot run on `num_envs` envs."""

    @classmethod
    def play_actor(
        cls, task: TaskConfig, settings: Any, obs: TensorDict, num_actions: int, weights: dict[str, Any]
    ) -> nn.Module:
        """The deterministic actor obs -> actions [N, num_actions] with a checkpoint's `weights`
        loaded (strict), with `as_onnx` and `as_jit` for export."""
        ...


@dataclass(frozen=True)
class Algorithm:
    name: str  # `--algo NAME`; its settings are the task's `[algo.NAME]` table
    settings_type: type  # that table's dataclass (`locomotion/config.py`)
    loop: Literal["on_policy", "off_policy"]  # which runner of `locomotion.train` drives it
    implementation: str  # "module:Class", imported by `load`
    bounded_actions: bool  # actions tanh-bounded in ±action_bound (an export's `actions.bound`)

    def settings(self, task: TaskConfig) -> Any:
        settings = getattr(task.algo, self.name)
        assert isinstance(settings, self.settings_type), f"algo.{self.name} is not a {self.settings_type}"
        return settings

    def load(self) -> type[Implementation]:
        module, _, name = self.implementation.partition(":")
        return cast("type[Implementation]", getattr(importlib.import_module(module), name))


DEFAULT_ALGORITHM = "ppo"
ALGORITHMS = {
    entry.name: entry
    for entry in (
        Algorithm("ppo", PPOConfig, "on_policy", "locomotion.algos.ppo:PPO", bounded_actions=False),
        Algorithm("sac", SACConfig, "off_policy", "locomotion.algos.sac:SAC", bounded_actions=True),
        Algorithm("td3", TD3Config, "off_policy", "locomotion.algos.td3:TD3", bounded_actions=True),
        Algorithm("ddpg", TD3Config, "off_policy", "locomotion.algos.td3:TD3", bounded_actions=True),
    )
}


def algorithm(name: str, kind: str = "algorithm") -> Algorithm:
    """The entry named `name`; an unknown name is a UserInputError listing the valid ones."""
    if name not in ALGORITHMS:
        raise unknown_name(kind, name, ALGORITHMS)
    return ALGORITHMS[name]
