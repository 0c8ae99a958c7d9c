"""Compose named terms into observation groups, a weighted reward and a termination signal."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import torch
from tensordict import TensorDict

from locomotion.config import ObsGroupConfig, RewardTermConfig, TerminationTermConfig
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


def _reset(terms: Iterable[Any], mask: torch.Tensor) -> None:
    """Reset the stateful terms (classes with `reset(mask)`) for the envs in `mask`."""
    for term in terms:
        if hasattr(term, "reset"):
            term.reset(mask)


@dataclass(frozen=True)
class ObsSlice:
    """Where one term sits in its group's flat observation vector (one history frame)."""

    name: str
    start: int
    size: int


class ObservationManager:
    """Observation groups (e.g. `policy`, `critic`) as one TensorDict of [N, history · d] tensors.

    Each term's value gets uniform noise (when the group's noise is on), then is scaled and clipped.
    The history is kept in place; each `compute` returns new tensors.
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
        # per group, each [d]: −noise, 2 · noise, scale, −clip, clip
        self._columns: dict[str, tuple[torch.Tensor, ...]] = {}
        self._noisy: dict[str, bool] = {}  # whether any term of the group has noise
        self._history: dict[str, torch.Tensor] = {}
        for group, cfg in groups.items():
            frame = self._frame(group, env)
            self._history[group] = frame[:, None].repeat(1, cfg.history, 1)  # [N, H, d]

    def _frame(self, group: str, env: LocomotionEnv, noise: bool = True) -> torch.Tensor:
        """One history frame [N, d]: clip((x + noise · (2u − 1)) · scale), per column, in one pass over
        the concatenated terms, so that a captured step replays a few kernels per group, not per term."""
        cfg = self.cfg[group]
        values = [term(env) for term in self._terms[group].values()]
        if group not in self.layout:
            self._lay_out(group, values, env)
        frame = torch.cat(values, dim=1)
        noise_low, noise_span, scale, clip_low, clip_high = self._columns[group]
        if noise and cfg.noise and self._noisy[group]:
            u = torch.rand(frame.shape, device=frame.device, generator=self._generator)
            frame = frame + torch.addcmul(noise_low, u, noise_span)  # noise · (2u − 1)
        return torch.clamp(frame * scale, clip_low, clip_high)

    def _lay_out(self, group: str, values: list[torch.Tensor], env: LocomotionEnv) -> None:
        """First call: check each term's output, and lay out the group's columns and their settings."""
        slices, start = [], 0
        for name, value in zip(self._terms[group], values, strict=True):
            _check_output(name, "Observation", value, env.num_envs, torch.float32, 2)
            slices.append(ObsSlice(name, start, value.shape[1]))
            start += value.shape[1]
        self.layout[group] = slices
        terms = self.cfg[group].terms

        def column(field: str) -> torch.Tensor:  # each term's setting, repeated over its columns
            settings = [getattr(terms[s.name], field) for s in slices for _ in range(s.size)]
            return torch.tensor(settings, dtype=torch.float32, device=env.device)

        noise, clip = column("noise"), column("clip")
        self._columns[group] = (-noise, 2 * noise, column("scale"), -clip, clip)
        self._noisy[group] = bool(noise.any())

    def compute(self, env: LocomotionEnv, reset_mask: torch.Tensor | None = None) -> TensorDict:
        """This step's observations. Envs in `reset_mask` start a fresh history."""
        return self._observe(env, reset_mask, advance=True)

    def peek(self, env: LocomotionEnv) -> TensorDict:
        """The observations of the present state without noise, the history left as it is: an
        episode's last, taken before its env resets. It draws nothing from the generator, so the
        env's random stream is the same whether or not it peeks."""
        return self._observe(env, None, advance=False)

    def _observe(self, env: LocomotionEnv, reset_mask: torch.Tensor | None, advance: bool) -> TensorDict:
        out = {}
        for group in self.cfg:
            frame = self._frame(group, env, noise=advance)
            history = self._history[group]
            shifted = torch.cat([history[:, 1:], frame[:, None]], dim=1)  # newest last
            if reset_mask is not None:
                shifted = torch.where(reset_mask[:, None, None], frame[:, None], shifted)
            if advance:
                history.copy_(shifted)
            out[group] = shifted.flatten(1)
        return TensorDict(out, batch_size=[env.num_envs])

    def dims(self) -> dict[str, int]:
        return {g: sum(s.size for s in self.layout[g]) * self.cfg[g].history for g in self.cfg}


class RewardManager:
    """r = Σᵢ wᵢ fᵢ dt (clipped at 0 if `only_positive`), with per-term episode sums for logging.

    `last` [N, K] holds this step's weighted terms and `episode_sums` [N, K] their sums over each
    env's episode, in the order of `names`; both are written in place.
    """

    def __init__(self, terms: Mapping[str, RewardTermConfig], env: LocomotionEnv, only_positive: bool):
        self.only_positive = only_positive
        self.names = list(terms)
        self._terms = [REWARDS.build(name, t.params, env, f"rewards.{name}") for name, t in terms.items()]
        self._scale = torch.tensor([t.weight * env.step_dt for t in terms.values()], device=env.device)
        self.episode_sums = torch.zeros(env.num_envs, len(terms), device=env.device)
        self.last = torch.zeros_like(self.episode_sums)
        self._checked = False

    def compute(self, env: LocomotionEnv, valid: torch.Tensor) -> torch.Tensor:
        """Total reward [N]. Envs not `valid` (faulted worlds) get 0 and add nothing to the sums."""
        values = [term(env) for term in self._terms]
        if not self._checked:
            for name, value in zip(self.names, values, strict=True):
                _check_output(name, "Reward", value, env.num_envs, torch.float32, 1)
            self._checked = True
        weighted = torch.where(valid[:, None], torch.stack(values, dim=1) * self._scale, 0.0)  # [N, K]
        self.last.copy_(weighted)
        self.episode_sums += weighted
        total = weighted.sum(dim=1)
        return total.clamp(min=0.0) if self.only_positive else total

    def reset(self, mask: torch.Tensor) -> torch.Tensor:
        """Close the episodes in `mask`: returns each term's sum over them [K], then zeroes them."""
        closed = (self.episode_sums * mask[:, None]).sum(dim=0)
        self.episode_sums.masked_fill_(mask[:, None], 0.0)
        _reset(self._terms, mask)
        return closed


class TerminationManager:
    """terminated = OR of the termination terms; `last` [N, K] holds which terms fired this step."""

    def __init__(self, terms: Mapping[str, TerminationTermConfig], env: LocomotionEnv):
        self.names = list(terms)
        self._terms = [
            TERMINATIONS.build(name, t.params, env, f"terminations.{name}") for name, t in terms.items()
        ]
        self.last = torch.zeros(env.num_envs, len(terms), dtype=torch.bool, device=env.device)
        self._checked = False

    def compute(self, env: LocomotionEnv) -> torch.Tensor:
        values = [term(env) for term in self._terms]
        if not self._checked:
            for name, value in zip(self.names, values, strict=True):
                _check_output(name, "Termination", value, env.num_envs, torch.bool, 1)
            self._checked = True
        if not values:
            return torch.zeros(env.num_envs, dtype=torch.bool, device=env.device)
        fired = torch.stack(values, dim=1)  # [N, K]
        self.last.copy_(fired)
        return fired.any(dim=1)

    def reset(self, mask: torch.Tensor) -> torch.Tensor:
        """Close the episodes in `mask`: returns how many of them each term ended [K], then clears
        their rows of `last`, so that an episode is counted once."""
        ended_by = (self.last & mask[:, None]).sum(dim=0)
        self.last.masked_fill_(mask[:, None], False)
        _reset(self._terms, mask)
        return ended_by


class EpisodeLog:
    """Means over the episodes that ended since the last `read()`, summed on the device, so that
    stepping never waits for the host; `read()` copies them out once."""

    def __init__(self, keys: list[str], device: str):
        self.keys = keys
        self._sums = torch.zeros(len(keys), device=device)
        self._count = torch.zeros((), device=device)

    def add(self, sums: torch.Tensor, count: torch.Tensor) -> None:
        """Add the per-key sums [K] over `count` (0-d) episodes that just ended."""
        self._sums += sums
        self._count += count

    def read(self) -> dict[str, float]:
        """Each key's mean per episode; empty when no episode ended."""
        *sums, count = torch.cat([self._sums, self._count[None]]).tolist()
        self._sums.zero_()
        self._count.zero_()
        return {key: value / count for key, value in zip(self.keys, sums, strict=True)} if count else {}
