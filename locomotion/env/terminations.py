"""Termination terms: `(env, *, params) -> bool Tensor[N]`, registered by name.

Terminations end an episode without bootstrapping. The time limit is not a term: the env
truncates at `episode_length_s`, and the learner bootstraps from the value there.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated

import torch

from locomotion.env.registry import Registry
from locomotion.ranges import FINITE, POSITIVE
from locomotion.rotations import tilt

if TYPE_CHECKING:
    from locomotion.env.env import LocomotionEnv

TERMINATIONS = Registry("termination")
register = TERMINATIONS.register


@register
def fall_contact(env: LocomotionEnv) -> torch.Tensor:
    """A body listed in the descriptor's `fall_bodies` touches the ground."""
    return env.state.fall_contact.any(dim=1)


@register
def bad_orientation(env: LocomotionEnv, *, limit: Annotated[float, POSITIVE] = 1.0) -> torch.Tensor:
    """The base tilts more than `limit` rad from upright."""
    return tilt(env.state.base_quat) > limit


@register
def base_too_low(env: LocomotionEnv, *, min_height: Annotated[float, FINITE]) -> torch.Tensor:
    """The base is less than `min_height` m above the ground."""
    ground = env.ground_height(env.state.base_pos[:, :2])
    return env.state.base_pos[:, 2] - ground < min_height
