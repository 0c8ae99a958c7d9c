"""Velocity commands: what each env's robot is asked to do, resampled every few seconds."""

from __future__ import annotations

import math

import torch

from locomotion.config import CommandConfig
from locomotion.env.sampling import UniformColumns


class VelocityCommand:
    """Commands [N, 3] = (vx, vy, yaw rate) in the base's heading frame, in m/s and rad/s.

    Each env draws a new command when its timer runs out. A `standing_fraction` of draws are zero.
    In heading mode the yaw rate follows a sampled heading: ωz = clip(k · wrap(ψ* − ψ), ωz range).
    `hold(mask, value)` pins commands (for evaluation and the viewer) until `release(mask)`.
    Every tensor here is written in place, so a captured step keeps reading the live values.
    """

    def __init__(self, cfg: CommandConfig, num_envs: int, device: str, generator: torch.Generator):
        self.cfg = cfg
        self._generator = generator
        self.value = torch.zeros(num_envs, 3, device=device)
        self.heading_target = torch.zeros(num_envs, device=device)
        self.time_left = torch.zeros(num_envs, device=device)
        self.held = torch.zeros(num_envs, dtype=torch.bool, device=device)
        self.standing = torch.zeros(num_envs, dtype=torch.bool, device=device)
        ranges = (cfg.lin_vel_x, cfg.lin_vel_y, cfg.ang_vel_z)
        self.ranges = torch.tensor(ranges, device=device)  # [3, 2] low, high; the curriculum widens vx
        step = cfg.curriculum.step
        self._widening = torch.tensor([-step, step], device=device)  # of the vx range's (low, high)
        # standing (< standing_fraction), heading target, time to the next draw
        self._draws = UniformColumns([(0.0, 1.0), (-math.pi, math.pi), cfg.resample_s], device, generator)

    def resample(self, mask: torch.Tensor) -> None:
        """Draw new commands, headings and resample times for envs in `mask` (unless held)."""
        mask = mask & ~self.held
        n = self.value.shape[0]
        low, high = self.ranges.unbind(1)  # the live ranges, which the curriculum widens
        u = torch.rand(n, 3, device=self.value.device, generator=self._generator)
        command = torch.addcmul(low, u, high - low)
        unit, heading, time_left = self._draws(n).unbind(1)
        standing = unit < self.cfg.standing_fraction
        command = torch.where(standing[:, None], 0.0, command)
        self.value.copy_(torch.where(mask[:, None], command, self.value))
        self.heading_target.copy_(torch.where(mask, heading, self.heading_target))
        self.time_left.copy_(torch.where(mask, time_left, self.time_left))
        self.standing.copy_(torch.where(mask, standing, self.standing))

    def update(self, dt: float, base_yaw: torch.Tensor) -> None:
        """Advance timers by `dt`, resample the envs whose time is up, and steer toward headings."""
        self.time_left -= dt
        self.resample(self.time_left <= 0)
        if self.cfg.heading:
            error = torch.remainder(self.heading_target - base_yaw + math.pi, 2 * math.pi) - math.pi
            low, high = self.ranges[2]
            rate = torch.clamp(self.cfg.heading_stiffness * error, low, high)
            steer = ~self.held & ~self.standing
            self.value[:, 2] = torch.where(steer, rate, self.value[:, 2])

    def hold(self, mask: torch.Tensor, value: torch.Tensor) -> None:
        """Pin the commands of envs in `mask` to `value` [N, 3] or [3]."""
        self.value.copy_(torch.where(mask[:, None], value, self.value))
        self.held |= mask

    def release(self, mask: torch.Tensor) -> None:
        self.held &= ~mask
        self.resample(mask)

    def widen(self, when: torch.Tensor) -> None:
        """Curriculum step, where the 0-d bool `when` holds: widen the vx range by `step` at both
        ends, up to its configured maximum (decided on the device, without a host sync)."""
        low, high = self.cfg.curriculum.max_lin_vel_x
        self.ranges[0].copy_((self.ranges[0] + self._widening * when).clamp(low, high))
