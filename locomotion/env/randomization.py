"""Domain randomization at reset, start states, and pushes during episodes."""

from __future__ import annotations

import math

import torch

from locomotion.config import RandomizationConfig
from locomotion.env.sampling import UniformColumns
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
        joint, velocity, offset = cfg.joint_pos_noise, cfg.base_velocity_noise, cfg.base_com_offset
        start = [(-math.pi, math.pi)]  # yaw, then (randomized) joint offsets and base velocity
        if cfg.enabled:
            start += [(-joint, joint)] * len(scene.joint_qpos_adr) + [(-velocity, velocity)] * 6
        self._start_draws = UniformColumns(start, sim.device, generator)
        # friction, added base mass, base COM offset (x, y, z), kp scale, kd scale
        physics = [cfg.friction, cfg.added_base_mass, *[(-offset, offset)] * 3, cfg.kp_scale, cfg.kd_scale]
        self._physics_draws = UniformColumns(physics, sim.device, generator)
        v = cfg.push_velocity
        self._kicks = UniformColumns([(-v, v), (-v, v)], sim.device, generator)  # Δvx, Δvy
        self._push_times = UniformColumns([cfg.push_interval_s], sim.device, generator)
        self._push_timer = torch.zeros(sim.num_worlds, device=sim.device)
        self._draw_push_times(torch.ones(sim.num_worlds, dtype=torch.bool, device=sim.device))

    def start_state(self, origins: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Start qpos [N, nq] and qvel [N, nv]: the home pose at `origins` [N, 3], facing a random yaw,
        with joint and base-velocity noise when randomization is on."""
        n = origins.shape[0]
        draw = self._start_draws(n)
        qpos = self._home.expand(n, -1).clone()
        qpos[:, 0:3] += origins
        qpos[:, 3:7] = yaw_quat(draw[:, 0])
        qvel = torch.zeros(n, self.sim.qvel.shape[1], device=self.sim.device)
        if self.cfg.enabled:
            joint_noise, base_velocity = draw[:, 1:].split([len(self._joint_qpos_adr), 6], dim=1)
            qpos[:, self._joint_qpos_adr] += joint_noise
            qvel[:, 0:6] = base_velocity
        return qpos, qvel

    def on_reset(self, mask: torch.Tensor) -> None:
        """Draw new physical parameters for the worlds in `mask` [N]."""
        self._draw_push_times(mask)
        if not self.cfg.enabled:
            return
        sim = self.sim
        friction, added_mass, com_offset, kp_scale, kd_scale = self._physics_draws(sim.num_worlds).split(
            [1, 1, 3, 1, 1], dim=1
        )
        sim.geom_friction[:, :, 0] = torch.where(mask[:, None], friction, sim.geom_friction[:, :, 0])
        mass = self._nominal_mass + added_mass[:, 0]
        sim.body_mass[:, self._base] = torch.where(mask, mass, sim.body_mass[:, self._base])
        com = self._nominal_com + com_offset
        sim.body_ipos[:, self._base] = torch.where(mask[:, None], com, sim.body_ipos[:, self._base])
        kp = self._kp * kp_scale
        kd = self._kd * kd_scale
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
        self.sim.qvel[:, 0:2] += torch.where(due[:, None], self._kicks(self.sim.num_worlds), 0.0)
        self._draw_push_times(due)

    def _draw_push_times(self, mask: torch.Tensor) -> None:
        times = self._push_times(self.sim.num_worlds)[:, 0]
        self._push_timer.copy_(torch.where(mask, times, self._push_timer))
