"""Domain randomization at reset, start states, and pushes during episodes."""

from __future__ import annotations

import math

import torch

from locomotion.config import RandomizationConfig
from locomotion.rotations import yaw_quat
from locomotion.sim.batched import BatchedSim


class Randomizer:
    """Writes each reset env's friction, base mass, base COM and PD gains, and pushes robots.

    Values are drawn per env at its reset (uniform in the configured ranges) and written in place
    into the simulator's per-world model fields, before the simulator's reset, which refreshes the
    fields derived from the masses. With `enabled` off the nominal values stay.
    """

    def __init__(self, cfg: RandomizationConfig, sim: BatchedSim, generator: torch.Generator):
        self.cfg = cfg
        self.sim = sim
        self._generator = generator
        scene = sim.scene
        self._base = scene.base_body
        self._nominal_mass = sim.body_mass[0, self._base].item()
        self._nominal_com = sim.body_ipos[0, self._base].clone()
        self._kp = torch.as_tensor(scene.joints.kp, dtype=torch.float32, device=sim.device)
        self._kd = torch.as_tensor(scene.joints.kd, dtype=torch.float32, device=sim.device)
        self._home = torch.as_tensor(scene.home_qpos, dtype=torch.float32, device=sim.device)
        self._joint_qpos_adr = torch.as_tensor(scene.joint_qpos_adr, device=sim.device)
        self._push_timer = torch.zeros(sim.num_worlds, device=sim.device)
        self._draw_push_times(torch.ones(sim.num_worlds, dtype=torch.bool, device=sim.device))

    def _uniform(self, bounds: tuple[float, float], shape: tuple[int, ...]) -> torch.Tensor:
        low, high = bounds
        u = torch.rand(shape, device=self.sim.device, generator=self._generator)
        return low + (high - low) * u

    def start_state(self, origins: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Start qpos [N, nq] and qvel [N, nv]: the home pose at `origins` [N, 3], facing a random yaw,
        with joint and base-velocity noise when randomization is on."""
        n = origins.shape[0]
        qpos = self._home.expand(n, -1).clone()
        qpos[:, 0:3] += origins
        qpos[:, 3:7] = yaw_quat(self._uniform((-math.pi, math.pi), (n,)))
        qvel = torch.zeros(n, self.sim.qvel.shape[1], device=self.sim.device)
        if self.cfg.enabled:
            noise = self.cfg.joint_pos_noise
            qpos[:, self._joint_qpos_adr] += self._uniform((-noise, noise), (n, len(self._joint_qpos_adr)))
            v = self.cfg.base_velocity_noise
            qvel[:, 0:6] = self._uniform((-v, v), (n, 6))
        return qpos, qvel

    def on_reset(self, mask: torch.Tensor) -> None:
        """Draw new physical parameters for the worlds in `mask` [N]."""
        self._draw_push_times(mask)
        if not self.cfg.enabled:
            return
        sim, cfg, n = self.sim, self.cfg, self.sim.num_worlds
        friction = self._uniform(cfg.friction, (n, 1))
        sim.geom_friction[:, :, 0] = torch.where(mask[:, None], friction, sim.geom_friction[:, :, 0])
        mass = self._nominal_mass + self._uniform(cfg.added_base_mass, (n,))
        sim.body_mass[:, self._base] = torch.where(mask, mass, sim.body_mass[:, self._base])
        offset = cfg.base_com_offset
        com = self._nominal_com + self._uniform((-offset, offset), (n, 3))
        sim.body_ipos[:, self._base] = torch.where(mask[:, None], com, sim.body_ipos[:, self._base])
        kp = self._kp * self._uniform(cfg.kp_scale, (n, 1))
        kd = self._kd * self._uniform(cfg.kd_scale, (n, 1))
        # Position actuator: gain = kp; bias = (0, −kp, −kd), so τ = kp q* − kp q − kd q̇.
        sim.actuator_gainprm[:, :, 0] = torch.where(mask[:, None], kp, sim.actuator_gainprm[:, :, 0])
        sim.actuator_biasprm[:, :, 1] = torch.where(mask[:, None], -kp, sim.actuator_biasprm[:, :, 1])
        sim.actuator_biasprm[:, :, 2] = torch.where(mask[:, None], -kd, sim.actuator_biasprm[:, :, 2])

    def push(self, dt: float) -> None:
        """Kick the base of each env whose push timer ran out: Δv_xy ~ U(±push_velocity)."""
        if not self.cfg.pushes:
            return
        self._push_timer -= dt
        due = self._push_timer <= 0
        v = self.cfg.push_velocity
        kick = self._uniform((-v, v), (self.sim.num_worlds, 2))
        self.sim.qvel[:, 0:2] += torch.where(due[:, None], kick, 0.0)
        self._draw_push_times(due)

    def _draw_push_times(self, mask: torch.Tensor) -> None:
        times = self._uniform(self.cfg.push_interval_s, (self.sim.num_worlds,))
        self._push_timer.copy_(torch.where(mask, times, self._push_timer))
