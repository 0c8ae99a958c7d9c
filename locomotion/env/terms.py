"""A task's term names and parameters, checked against the registries before an env is built or a
run directory is made. Apart from the managers, so the check needs torch but not tensordict."""

from __future__ import annotations

from locomotion.config import TaskConfig
from locomotion.env.observations import OBSERVATIONS
from locomotion.env.rewards import REWARDS
from locomotion.env.terminations import TERMINATIONS


def check_terms(task: TaskConfig) -> None:
    """Every term name and parameter of `task`: an unknown name or a bad parameter raises, naming
    its place (`rewards.feet_air_time.threshold`)."""
    for group, cfg in task.observations.items():
        for name, term in cfg.terms.items():
            OBSERVATIONS.check(name, term.params, f"observations.{group}.terms.{name}")
    for name, reward in task.rewards.items():
        REWARDS.check(name, reward.params, f"rewards.{name}")
    for name, termination in task.terminations.items():
        TERMINATIONS.check(name, termination.params, f"terminations.{name}")
