"""Compose named terms into observation groups, a weighted reward and a termination signal."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import torch
from tensordict import TensorDict

from locomotion.config import ObsGroupConfig, RewardTermConfig, TaskConfig, TerminationTermConfig
from locomotion.env.observations import OBSERVATIONS
from locomotion.env.rewards import REWARDS
from locomotion.env.terminations import TERMINATIONS

if TYPE_CHECKING:
    from locomotion.env.env import LocomotionEnv


def _check_output(name: str, kind: str, value: Any, num_envs: int, dtype: torch.dtype, ndim: int) -> None:
    """First-call check of a term's output, so a wrong term fails at build time with its name."""
    if not isinstance(value, torch.Tensor) or value.dtype != dtype or value.ndim != ndim:
        got = (
            f"{value.dtype} of shape {tuple(value.shape)}" if isinstance(value, torch.Tensor) else type(value)
        )
        raise TypeError(f"{kind} term {name!r} must return a {ndim}-D {dtype} tensor, got {got}")
    if value.shape[0] != num_envs:
        raise TypeError(f"{kind} term {name!r} returned {value.shape[0]} rows for {num_envs} envs")


def _reset(terms: Mapping[str, Any], mask: torch.Tensor) -> None:
    for term in terms.values():
        if hasattr(term, "reset"):
            term.reset(mask)


@dataclass(frozen=True)
class ObsSlice:
    """Where one term sits in its group's flat observation vector (one history frame)."""

    name: str
    start: int
    size: int
    scale: float


def check_terms(task: TaskConfig) -> None:
    """Every term name and parameter of `task`, checked before an env is built or a run dir made."""
    for group, cfg in task.observations.items():
        for name, term in cfg.terms.items():
            OBSERVATIONS.check(name, term.params, f"observations.{group}.terms.{name}")
    for name, reward in task.rewards.items():
        REWARDS.check(name, reward.params, f"rewards.{name}")
    for name, termination in task.terminations.items():
        TERMINATIONS.check(name, termination.params, f"terminations.{name}")


class ObservationManager:
    """Observation groups (e.g. `policy`, `critic`) as one TensorDict of [N, history · d] tensors.

    Each term's value gets uniform noise (when the group's noise is on), then is scaled and clipped.
    """

    def __init__(self, groups: Mapping[str, ObsGroupConfig], env: LocomotionEnv, generator: torch.Generator):
        self.cfg = groups
        self._generator = generator
        self._terms = {
            group: {
                name: OBSERVATIONS.build(name, term.params, env, f"observations.{group}.terms.{name}")
                for name, term in cfg.terms.items()
            }
            for group, cfg in groups.items()
        }
        self.layout: dict[str, list[ObsSlice]] = {}
        self._history: dict[str, torch.Tensor] = {}
        for group, cfg in groups.items():
            frame = self._frame(group, env)
            self._history[group] = frame[:, None].repeat(1, cfg.history, 1)  # [N, H, d]

    def _frame(self, group: str, env: LocomotionEnv) -> torch.Tensor:
        cfg = self.cfg[group]
        parts, first_call = [], group not in self.layout
        start = 0
        slices = []
        for name, term in self._terms[group].items():
            term_cfg = cfg.terms[name]
            value = term(env)
            if first_call:
                _check_output(name, "Observation", value, env.num_envs, torch.float32, 2)
                slices.append(ObsSlice(name, start, value.shape[1], term_cfg.scale))
                start += value.shape[1]
            if cfg.noise and term_cfg.noise > 0:
                u = torch.rand(value.shape, device=value.device, generator=self._generator)
                value = value + (2 * u - 1) * term_cfg.noise
            parts.append((value * term_cfg.scale).clamp(-term_cfg.clip, term_cfg.clip))
        if first_call:
            self.layout[group] = slices
        return torch.cat(parts, dim=1)

    def compute(self, env: LocomotionEnv, reset_mask: torch.Tensor | None = None) -> TensorDict:
        """This step's observations. Envs in `reset_mask` start a fresh history."""
        out = {}
        for group in self.cfg:
            frame = self._frame(group, env)
            history = torch.roll(self._history[group], shifts=-1, dims=1)
            history[:, -1] = frame
            if reset_mask is not None:
                history = torch.where(reset_mask[:, None, None], frame[:, None], history)
            self._history[group] = history
            out[group] = history.flatten(1)
        return TensorDict(out, batch_size=[env.num_envs])

    def dims(self) -> dict[str, int]:
        return {g: sum(s.size for s in self.layout[g]) * self.cfg[g].history for g in self.cfg}


class RewardManager:
    """r = Σᵢ wᵢ fᵢ dt (clipped at 0 if `only_positive`), with per-term episode sums for logging."""

    def __init__(
        self, terms: Mapping[str, RewardTermConfig], env: LocomotionEnv, only_positive: bool = False
    ):
        self.only_positive = only_positive
        self.weights = {name: term.weight for name, term in terms.items()}
        self._terms = {
            name: REWARDS.build(name, t.params, env, f"rewards.{name}") for name, t in terms.items()
        }
        self.episode_sums = {name: torch.zeros(env.num_envs, device=env.device) for name in terms}
        self.last = {name: torch.zeros(env.num_envs, device=env.device) for name in terms}  # weighted
        self._checked = False

    def compute(self, env: LocomotionEnv, valid: torch.Tensor) -> torch.Tensor:
        """Total reward [N]. Envs not `valid` (faulted worlds) get 0 and add nothing to the sums."""
        total = torch.zeros(env.num_envs, device=env.device)
        for name, term in self._terms.items():
            value = term(env)
            if not self._checked:
                _check_output(name, "Reward", value, env.num_envs, torch.float32, 1)
            weighted = torch.where(valid, value * (self.weights[name] * env.step_dt), 0.0)
            self.last[name] = weighted
            self.episode_sums[name] += weighted
            total += weighted
        self._checked = True
        return total.clamp(min=0.0) if self.only_positive else total

    def reset(self, mask: torch.Tensor, episode_length_s: float) -> dict[str, torch.Tensor]:
        """Close the episodes in `mask`: mean per-second sums `Episode_Reward/<term>`, then zero them."""
        count = mask.sum().clamp(min=1)
        log = {}
        for name, sums in self.episode_sums.items():
            log[f"Episode_Reward/{name}"] = (sums * mask).sum() / count / episode_length_s
            sums.masked_fill_(mask, 0.0)
        _reset(self._terms, mask)
        return log


class TerminationManager:
    """terminated = OR of the termination terms, with each term's share logged."""

    def __init__(self, terms: Mapping[str, TerminationTermConfig], env: LocomotionEnv):
        self._terms = {
            name: TERMINATIONS.build(name, t.params, env, f"terminations.{name}") for name, t in terms.items()
        }
        self.last: dict[str, torch.Tensor] = {}
        self._checked = False

    def compute(self, env: LocomotionEnv) -> torch.Tensor:
        terminated = torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
        for name, term in self._terms.items():
            value = term(env)
            if not self._checked:
                _check_output(name, "Termination", value, env.num_envs, torch.bool, 1)
            self.last[name] = value
            terminated |= value
        self._checked = True
        return terminated

    def reset(self, mask: torch.Tensor) -> dict[str, torch.Tensor]:
        count = mask.sum().clamp(min=1)
        log = {
            f"Episode_Termination/{name}": (value & mask).sum() / count for name, value in self.last.items()
        }
        _reset(self._terms, mask)
        return log
