"""RobotState: contact fields read off the scene's contact sensor blocks, fields' shapes, and their device."""

from __future__ import annotations

from types import SimpleNamespace

import torch

from locomotion.env.env import LocomotionEnv
from locomotion.env.state import RobotState

SIM_VIEWS = ("qpos", "qvel", "sensordata", "actuator_force")  # what RobotState reads of the sim


def _write_block(env: LocomotionEnv, name: str, values: torch.Tensor) -> None:
    """Put `values` [N, count, width] into the sensor block `name` of sensordata."""
    block = env.sim.scene.sensors[name]
    env.sim.sensordata[:, block.adr : block.stop] = values.reshape(env.num_envs, -1)


def test_a_part_touches_when_its_sensor_found_one_contact_or_more(go1_env):
    env, n = go1_env, go1_env.num_envs
    blocks = env.sim.scene.sensors
    # Foot f of env e found (e + f) % 3 contacts: 0, 1 and 2 all occur. Forces are distinct numbers.
    feet = blocks["foot_contact"].count
    counts = (torch.arange(n)[:, None] + torch.arange(feet)) % 3
    forces = torch.arange(n * feet * 3, dtype=torch.float32).reshape(n, feet, 3) + 1.0
    fall = torch.zeros(n, blocks["fall_contact"].count, 1)
    fall[0, 2] = 1.0  # one contact on env 0's third fall body
    undesired = torch.zeros(n, blocks["undesired_contact"].count, 1)
    undesired[1, -1] = 1.0
    try:
        _write_block(env, "foot_contact", torch.cat([counts[..., None].float(), forces], dim=-1))
        _write_block(env, "fall_contact", fall)
        _write_block(env, "undesired_contact", undesired)
        env.state.update()
        assert torch.equal(env.state.foot_contact, counts > 0)
        torch.testing.assert_close(env.state.foot_force, forces)
        assert torch.equal(env.state.fall_contact, fall[..., 0] > 0) and env.state.fall_contact.sum() == 1
        assert torch.equal(env.state.undesired_contact, undesired[..., 0] > 0)
    finally:
        env.reset()  # the sensors as the sim has them


def test_fields_have_one_row_per_env_and_the_documented_widths(go1_env):
    state, n, nj = go1_env.state, go1_env.num_envs, go1_env.num_actions
    widths = {"base_pos": 3, "base_quat": 4, "base_lin_vel": 3, "base_ang_vel": 3, "projected_gravity": 3}
    for name, width in widths.items():
        assert getattr(state, name).shape == (n, width), name
    for name in ("joint_pos", "joint_vel", "joint_torque", "joint_acc"):
        assert getattr(state, name).shape == (n, nj), name


def test_every_tensor_lives_on_the_sim_s_device(go1_env):
    # A simulator stand-in on the "meta" device (shapes only): a tensor made without the sim's
    # device would land on the CPU.
    sim = go1_env.sim
    views = {name: torch.zeros_like(getattr(sim, name), device="meta") for name in SIM_VIEWS}
    stand_in = SimpleNamespace(scene=sim.scene, device="meta", num_worlds=go1_env.num_envs, **views)
    state = RobotState(stand_in, policy_dt=0.02)
    tensors = [v for v in vars(state).values() if isinstance(v, torch.Tensor)] + list(state.sensors.values())
    assert len(tensors) > 20 and {t.device.type for t in tensors} == {"meta"}
