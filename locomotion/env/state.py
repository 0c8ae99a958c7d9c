"""The robot quantities that terms read, computed once per policy step from the simulator's views."""

from __future__ import annotations

import torch

from locomotion.rotations import rotate_inverse
from locomotion.sim.batched import BatchedSim
from locomotion.sim.sensors import SensorBlock


class RobotState:
    """Derived state of every env's robot, refreshed by `update()` after each step and reset.

    Frames: `base_*_vel` and `projected_gravity` are in the base frame; positions are in the world.
    Every field is recomputed from the simulator's buffers by `update()`, except `last_joint_vel`,
    the one value carried between steps, which is written in place.

    `sensors` holds each block of the scene's sensor table (`locomotion.sim.sensors.SENSORS`) by
    name, [N, count, width]: a term reads e.g. `state.sensors["foot_vel"]` [N, n_feet, 3]. The
    contact fields (`foot_contact`, `foot_force`, `fall_contact`, `undesired_contact`) are derived
    from those blocks, here and nowhere else.
    """

    def __init__(self, sim: BatchedSim, policy_dt: float):
        self._sim = sim
        self._dt = policy_dt
        scene = sim.scene
        device = sim.device
        self._qpos_adr = torch.as_tensor(scene.joint_qpos_adr, device=device)
        self._dof_adr = torch.as_tensor(scene.joint_dof_adr, device=device)
        self.default_joint_pos = torch.as_tensor(scene.joints.default_pos, dtype=torch.float32, device=device)
        joint_ids = [scene.model.joint(name).id for name in scene.joints.names]
        self.joint_limits = torch.as_tensor(
            scene.model.jnt_range[joint_ids], dtype=torch.float32, device=device
        )
        self._gravity = torch.tensor([0.0, 0.0, -1.0], device=device)
        self.update()
        self.last_joint_vel = self.joint_vel.clone()

    def update(self) -> None:
        sim = self._sim
        self.base_pos = sim.qpos[:, 0:3]  # [N, 3]
        self.base_quat = sim.qpos[:, 3:7]  # [N, 4] w, x, y, z
        # the free joint's linear velocity (world frame) and gravity's direction, into the base frame
        world = torch.stack([sim.qvel[:, 0:3], self._gravity.expand(sim.num_worlds, 3)], dim=1)
        self.base_lin_vel, self.projected_gravity = rotate_inverse(self.base_quat[:, None], world).unbind(1)
        self.base_ang_vel = sim.qvel[:, 3:6]  # free joint: already in the base frame
        self.joint_pos = sim.qpos[:, self._qpos_adr]  # [N, nj]
        self.joint_vel = sim.qvel[:, self._dof_adr]
        self.joint_torque = sim.actuator_force  # [N, nj] in actuator (= joint) order
        sensors = {name: _block(sim, block) for name, block in sim.scene.sensors.items()}
        self.sensors = sensors  # [N, count, width] each
        # A contact sensor's first value is the number of contacts found: touching means > 0.
        self.foot_contact = sensors["foot_contact"][..., 0] > 0  # [N, n_feet]
        self.foot_force = sensors["foot_contact"][..., 1:]  # [N, n_feet, 3]
        self.fall_contact = sensors["fall_contact"][..., 0] > 0  # [N, n_fall]
        self.undesired_contact = sensors["undesired_contact"][..., 0] > 0  # [N, n_undesired], maybe 0 wide

    @property
    def joint_acc(self) -> torch.Tensor:
        """[N, nj] rad/s², by finite difference over the policy step."""
        return (self.joint_vel - self.last_joint_vel) / self._dt

    def end_step(self) -> None:
        """Remember this step's joint velocities for the next step's accelerations."""
        self.last_joint_vel.copy_(self.joint_vel)

    def reset(self, mask: torch.Tensor) -> None:
        """After a reset: refresh, and make the reset envs' accelerations zero."""
        self.update()
        self.last_joint_vel.copy_(torch.where(mask[:, None], self.joint_vel, self.last_joint_vel))


def _block(sim: BatchedSim, block: SensorBlock) -> torch.Tensor:
    """[N, count, width] view of a sensor block."""
    return sim.sensordata[:, block.adr : block.stop].reshape(sim.num_worlds, block.count, block.width)
