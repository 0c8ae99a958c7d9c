"""Observation terms: `(env, *, params) -> Tensor[N, d]`, registered by name."""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated

import torch

from locomotion.env.registry import Registry
from locomotion.ranges import POSITIVE
from locomotion.rotations import yaw

if TYPE_CHECKING:
    from locomotion.env.env import LocomotionEnv

OBSERVATIONS = Registry("observation")
register = OBSERVATIONS.register


@register
def base_lin_vel(env: LocomotionEnv) -> torch.Tensor:
    """Base linear velocity in the base frame, m/s. [N, 3]"""
    return env.state.base_lin_vel


@register
def base_ang_vel(env: LocomotionEnv) -> torch.Tensor:
    """Base angular velocity in the base frame, rad/s. [N, 3]"""
    return env.state.base_ang_vel


@register
def projected_gravity(env: LocomotionEnv) -> torch.Tensor:
    """Unit gravity vector in the base frame. [N, 3]"""
    return env.state.projected_gravity


@register
def velocity_commands(env: LocomotionEnv) -> torch.Tensor:
    """Commanded (vx, vy, yaw rate). [N, 3]"""
    return env.commands.value


@register
def joint_pos(env: LocomotionEnv) -> torch.Tensor:
    """Joint positions relative to the default pose, rad. [N, nj]"""
    return env.state.joint_pos - env.state.default_joint_pos


@register
def joint_vel(env: LocomotionEnv) -> torch.Tensor:
    """Joint velocities, rad/s. [N, nj]"""
    return env.state.joint_vel


@register
def last_action(env: LocomotionEnv) -> torch.Tensor:
    """The action applied in the last step. [N, nj]"""
    return env.actions


@register
def foot_contact(env: LocomotionEnv) -> torch.Tensor:
    """1 where a foot touches the ground (privileged). [N, n_feet]"""
    return env.state.foot_contact.float()


@register
def base_height(env: LocomotionEnv) -> torch.Tensor:
    """Base height above the ground, m (privileged). [N, 1]"""
    return (env.state.base_pos[:, 2] - env.ground_height(env.state.base_pos[:, :2]))[:, None]


@register
class height_scan:  # lower case: terms are named like functions
    """Base height above the ground at a grid of points around the base, in its yaw frame, m.

    The grid spans `size` (m, forward × sideways) every `resolution` m; [N, points], row-major with
    x (forward) varying slowest. On flat ground every entry is the base height.
    """

    def __init__(
        self,
        env: LocomotionEnv,
        *,
        size: Annotated[tuple[float, float], POSITIVE] = (1.6, 1.0),
        resolution: Annotated[float, POSITIVE] = 0.1,
    ):
        xs = torch.arange(-size[0] / 2, size[0] / 2 + 1e-6, resolution, device=env.device)
        ys = torch.arange(-size[1] / 2, size[1] / 2 + 1e-6, resolution, device=env.device)
        self.points = torch.cartesian_prod(xs, ys)  # [P, 2] in the yaw frame

    def __call__(self, env: LocomotionEnv) -> torch.Tensor:
        heading = yaw(env.state.base_quat)  # [N]
        cos, sin = torch.cos(heading)[:, None], torch.sin(heading)[:, None]
        x, y = self.points[:, 0], self.points[:, 1]
        # world xy = base xy + R(ψ) p
        world = torch.stack([cos * x - sin * y, sin * x + cos * y], dim=-1) + env.state.base_pos[:, None, :2]
        return env.state.base_pos[:, 2:3] - env.ground_height(world)  # [N, P]
