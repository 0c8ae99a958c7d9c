"""Reward terms: `(env, *, params) -> Tensor[N]`, registered by name.

Each returns the raw quantity; the task file gives its weight, and the env sums weight · value · dt.
Penalties return positive values and carry negative weights.
"""

from __future__ import annotations

import re
from typing import TYPE_CHECKING, Annotated

import torch

from locomotion.env.registry import Registry
from locomotion.errors import UserInputError
from locomotion.ranges import NON_NEGATIVE, POSITIVE, Range

if TYPE_CHECKING:
    from locomotion.env.env import LocomotionEnv

REWARDS = Registry("reward")
register = REWARDS.register


@register
def track_lin_vel_xy(env: LocomotionEnv, *, std: Annotated[float, POSITIVE] = 0.5) -> torch.Tensor:
    """exp(−‖v*_xy − v_xy‖² / σ²), base frame."""
    error = (env.commands.value[:, :2] - env.state.base_lin_vel[:, :2]).square().sum(dim=1)
    return torch.exp(-error / std**2)


@register
def track_ang_vel_z(env: LocomotionEnv, *, std: Annotated[float, POSITIVE] = 0.5) -> torch.Tensor:
    """exp(−(ω*_z − ω_z)² / σ²)."""
    error = (env.commands.value[:, 2] - env.state.base_ang_vel[:, 2]).square()
    return torch.exp(-error / std**2)


@register
def lin_vel_z(env: LocomotionEnv) -> torch.Tensor:
    """v_z², base frame."""
    return env.state.base_lin_vel[:, 2].square()


@register
def ang_vel_xy(env: LocomotionEnv) -> torch.Tensor:
    """‖ω_xy‖²: roll and pitch rates."""
    return env.state.base_ang_vel[:, :2].square().sum(dim=1)


@register
def flat_orientation(env: LocomotionEnv) -> torch.Tensor:
    """‖g_xy‖² of the projected gravity: zero when the base is level."""
    return env.state.projected_gravity[:, :2].square().sum(dim=1)


@register
def joint_torques(env: LocomotionEnv) -> torch.Tensor:
    """‖τ‖²."""
    return env.state.joint_torque.square().sum(dim=1)


@register
def joint_acc(env: LocomotionEnv) -> torch.Tensor:
    """‖q̈‖²."""
    return env.state.joint_acc.square().sum(dim=1)


@register
def action_rate(env: LocomotionEnv) -> torch.Tensor:
    """‖a_t − a_{t−1}‖²."""
    return (env.actions - env.last_actions).square().sum(dim=1)


@register
def safety_correction(env: LocomotionEnv) -> torch.Tensor:
    """‖q*_safe − q*‖²: how far the safety filter moved the policy's PD targets this step (rad²), 0
    with the filter off. Penalized, it charges the policy for how far the filter had to move its
    targets."""
    if env.safety is None:
        return torch.zeros(env.num_envs, device=env.device)
    return env.safety.correction.square().sum(dim=1)


@register
def joint_pos_limits(
    env: LocomotionEnv, *, soft_ratio: Annotated[float, Range(gt=0, le=1)] = 0.9
) -> torch.Tensor:
    """Σ distance outside the soft limits, which are the joint range shrunk about its middle."""
    limits = env.state.joint_limits  # [nj, 2]
    middle, half = limits.mean(dim=1), 0.5 * (limits[:, 1] - limits[:, 0]) * soft_ratio
    q = env.state.joint_pos
    below = (middle - half - q).clamp(min=0)
    above = (q - middle - half).clamp(min=0)
    return (below + above).sum(dim=1)


@register
def undesired_contacts(env: LocomotionEnv) -> torch.Tensor:
    """Number of the descriptor's undesired-contact bodies touching the ground."""
    return env.state.undesired_contact.float().sum(dim=1)


@register
def feet_slip(env: LocomotionEnv) -> torch.Tensor:
    """Σ over feet in contact of ‖v_foot,xy‖²."""
    speed = env.state.sensors["foot_vel"][..., :2].square().sum(dim=-1)  # [N, n_feet]
    return (speed * env.state.foot_contact).sum(dim=1)


@register
def base_height(env: LocomotionEnv, *, target: Annotated[float, POSITIVE]) -> torch.Tensor:
    """(h − h*)², h measured from the ground under the base."""
    ground = env.ground_height(env.state.base_pos[:, :2])
    return (env.state.base_pos[:, 2] - ground - target).square()


@register
def stand_still(
    env: LocomotionEnv, *, command_threshold: Annotated[float, NON_NEGATIVE] = 0.1
) -> torch.Tensor:
    """Σ |q − q_default| while the command is (near) zero."""
    still = env.commands.value.norm(dim=1) < command_threshold
    deviation = (env.state.joint_pos - env.state.default_joint_pos).abs().sum(dim=1)
    return deviation * still


@register
def termination(env: LocomotionEnv) -> torch.Tensor:
    """1 when the episode ends by a termination (a fall), not by the time limit."""
    return env.terminated.float()


@register
class feet_air_time:
    """Σ over feet landing this step of (t_air − threshold), while the command is nonzero.

    Rewards long steps, so the gait lifts its feet; zero when standing still.
    """

    def __init__(
        self,
        env: LocomotionEnv,
        *,
        threshold: Annotated[float, NON_NEGATIVE] = 0.4,
        command_threshold: Annotated[float, NON_NEGATIVE] = 0.1,
    ):
        self.threshold = threshold
        self.command_threshold = command_threshold
        self.air_time = torch.zeros_like(env.state.foot_contact, dtype=torch.float32)  # [N, n_feet]
        self.was_in_contact = torch.ones_like(env.state.foot_contact)

    def __call__(self, env: LocomotionEnv) -> torch.Tensor:
        contact = env.state.foot_contact
        landing = contact & ~self.was_in_contact
        self.air_time += env.step_dt
        reward = ((self.air_time - self.threshold) * landing).sum(dim=1)
        self.air_time.masked_fill_(contact, 0.0)
        self.was_in_contact.copy_(contact)
        moving = env.commands.value.norm(dim=1) > self.command_threshold
        return reward * moving

    def reset(self, mask: torch.Tensor) -> None:
        self.air_time.masked_fill_(mask[:, None], 0.0)
        self.was_in_contact.masked_fill_(mask[:, None], True)


@register
def alive(env: LocomotionEnv) -> torch.Tensor:
    """1 for every step the robot is up."""
    return torch.ones(env.num_envs, device=env.device)


@register
class joint_deviation:
    """Σ |q − q_default| over the joints whose names match the regex `joints`."""

    def __init__(self, env: LocomotionEnv, *, joints: str = ".*"):
        names = env.sim.scene.joints.names
        selected = [i for i, name in enumerate(names) if re.fullmatch(joints, name)]
        if not selected:
            raise UserInputError(f"joint_deviation: {joints!r} matches no joint; joints are {list(names)}")
        self.index = torch.tensor(selected, device=env.device)

    def __call__(self, env: LocomotionEnv) -> torch.Tensor:
        deviation = env.state.joint_pos - env.state.default_joint_pos
        return deviation[:, self.index].abs().sum(dim=1)
