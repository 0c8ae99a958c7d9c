"""Gait quality for `eval`: how a policy walks, beside how well it tracks.

Tracking errors alone reward shuffling and vibrating gaits. These measures, averaged over the steps
that eval counts (robots still up, after the warm-up), tell them apart:

    air time          s     mean time a foot was off the ground before each landing
    slip              m/s   mean ‖v_foot,xy‖ of the feet in contact
    base height       m     mean base height above the ground
    roll, pitch std   rad   spread of the base's roll and pitch angles
    torque RMS        N·m   √(mean over joints and steps of τ²)
    power             W     mean mechanical power P = Σ_j |τ_j q̇_j|
    cost of transport -     CoT = P̄ / (m g v̄), v̄ the mean horizontal base speed; none below 0.1 m/s
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch

if TYPE_CHECKING:
    from locomotion.env.env import LocomotionEnv

MIN_SPEED_FOR_COT = 0.1  # m/s: standing still has no meaningful cost of transport


def roll_pitch(quat: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Roll and pitch (rad) of orientations (w, x, y, z) [..., 4], in the ZYX (yaw-pitch-roll) order."""
    w, x, y, z = quat.unbind(-1)
    roll = torch.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = torch.asin((2 * (w * y - z * x)).clamp(-1.0, 1.0))
    return roll, pitch


def mechanical_power(torque: torch.Tensor, joint_vel: torch.Tensor) -> torch.Tensor:
    """P [N] = Σ_j |τ_j q̇_j| (W), from torques [N, nj] (N·m) and joint velocities [N, nj] (rad/s)."""
    return (torque * joint_vel).abs().sum(dim=-1)


def cost_of_transport(power: float, mass: float, gravity: float, speed: float) -> float:
    """CoT = P / (m g v): dimensionless; NaN below `MIN_SPEED_FOR_COT`."""
    return power / (mass * gravity * speed) if speed >= MIN_SPEED_FOR_COT else math.nan


class GaitMetrics:
    """Per-env sums of the gait measures over the counted steps, kept in place on the device."""

    SUMS = ("steps", "air", "landings", "slip", "contacts", "height", "roll", "roll2", "pitch", "pitch2",
            "torque2", "power", "speed")  # fmt: skip

    def __init__(self, env: LocomotionEnv):
        n, device = env.num_envs, env.device
        self.env = env
        self.sums = {name: torch.zeros(n, device=device) for name in self.SUMS}
        self.air_time = torch.zeros_like(env.state.foot_contact, dtype=torch.float32)  # [N, feet]
        self.was_in_contact = torch.ones_like(env.state.foot_contact)
        self.mass = env.sim.body_mass.sum(dim=1).clone()  # [N] kg, the whole robot
        self.gravity = float(torch.as_tensor(env.sim.scene.model.opt.gravity).norm())

    def add(self, counted: torch.Tensor) -> None:
        """Add this step for the envs in `counted` [N] bool; foot air times run for every env."""
        env, state, sums, c = self.env, self.env.state, self.sums, counted.float()
        contact = state.foot_contact
        landing = contact & ~self.was_in_contact
        self.air_time += env.step_dt
        sums["air"] += (self.air_time * landing).sum(dim=1) * c
        sums["landings"] += landing.sum(dim=1) * c
        self.air_time.masked_fill_(contact, 0.0)
        self.was_in_contact.copy_(contact)
        sums["slip"] += (state.sensors["foot_vel"][..., :2].norm(dim=-1) * contact).sum(dim=1) * c
        sums["contacts"] += contact.sum(dim=1) * c
        sums["height"] += (state.base_pos[:, 2] - env.ground_height(state.base_pos[:, :2])) * c
        roll, pitch = roll_pitch(state.base_quat)
        sums["roll"] += roll * c
        sums["roll2"] += roll.square() * c
        sums["pitch"] += pitch * c
        sums["pitch2"] += pitch.square() * c
        sums["torque2"] += state.joint_torque.square().mean(dim=1) * c
        sums["power"] += mechanical_power(state.joint_torque, state.joint_vel) * c
        sums["speed"] += state.base_lin_vel[:, :2].norm(dim=1) * c
        sums["steps"] += c

    def summary(self, envs: torch.Tensor) -> dict[str, float]:
        """The measures over the envs in `envs` [N] bool (NaN where nothing was counted)."""
        total = {name: float(value[envs].sum()) for name, value in self.sums.items()}

        def mean(name: str, per: str = "steps") -> float:
            return total[name] / total[per] if total[per] else math.nan

        def spread(name: str) -> float:  # σ = √(E[x²] − E[x]²)
            return math.sqrt(max(mean(f"{name}2") - mean(name) ** 2, 0.0)) if total["steps"] else math.nan

        power, speed = mean("power"), mean("speed")
        mass = float(self.mass[envs].mean())
        return {
            "air_time_s": mean("air", "landings"),
            "slip_m_s": mean("slip", "contacts"),
            "base_height_m": mean("height"),
            "roll_std_rad": spread("roll"),
            "pitch_std_rad": spread("pitch"),
            "torque_rms_nm": math.sqrt(mean("torque2")) if total["steps"] else math.nan,
            "power_w": power,
            "cost_of_transport": cost_of_transport(power, mass, self.gravity, speed),
        }
