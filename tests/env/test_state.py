"""RobotState's contact fields, read off the scene's contact sensor blocks, and its fields' shapes."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import torch

from locomotion.config import load_task
from locomotion.env.env import LocomotionEnv
from locomotion.env.state import RobotState

NUM_ENVS = 2
SIM_VIEWS = ("qpos", "qvel", "sensordata", "actuator_force")  # what RobotState reads of the sim


@pytest.fixture(scope="module")
def go1_env() -> LocomotionEnv:
    return LocomotionEnv(load_task("go1-flat"), NUM_ENVS, device="cpu")


def _write_block(env: LocomotionEnv, name: str, values: torch.Tensor) -> None:
    """Put `values` [N, count, width] into the sensor block `name` of sensordata."""
    block = env.sim.scene.sensors[name]
    env.sim.sensordata[:, block.adr : block.stop] = values.reshape(NUM_ENVS, -1)


def test_a_part_touches_when_its_sensor_found_one_contact_or_more(go1_env):
    env = go1_env
    # env 0's four feet found 0, 1, 2 and 3 contacts; env 1's none. Forces are distinct numbers.
    counts = torch.tensor([[0.0, 1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 0.0]])
    forces = torch.arange(NUM_ENVS * 4 * 3, dtype=torch.float32).reshape(NUM_ENVS, 4, 3) + 1.0
    _write_block(env, "foot_contact", torch.cat([counts[..., None], forces], dim=-1))
    fall = torch.zeros(NUM_ENVS, 9, 1)
    fall[0, 2] = 1.0  # one contact on env 0's third fall body
    _write_block(env, "fall_contact", fall)
    undesired = torch.zeros(NUM_ENVS, 4, 1)
    undesired[1, 3] = 1.0
    _write_block(env, "undesired_contact", undesired)
    env.state.update()
    assert env.state.foot_contact.tolist() == [[False, True, True, True], [False] * 4]
    torch.testing.assert_close(env.state.foot_force, forces)
    assert env.state.fall_contact.tolist() == [[i == 2 for i in range(9)], [False] * 9]
    assert env.state.undesired_contact.tolist() == [[False] * 4, [False, False, False, True]]
    env.reset()


def test_fields_have_one_row_per_env_and_the_documented_widths(go1_env):
    state, nj = go1_env.state, go1_env.num_actions
    widths = {"base_pos": 3, "base_quat": 4, "base_lin_vel": 3, "base_ang_vel": 3, "projected_gravity": 3}
    for name, width in widths.items():
        assert getattr(state, name).shape == (NUM_ENVS, width), name
    for name in ("joint_pos", "joint_vel", "joint_torque", "joint_acc"):
        assert getattr(state, name).shape == (NUM_ENVS, nj), name


def test_every_tensor_lives_on_the_sim_s_device(go1_env):
    # A simulator stand-in on the "meta" device (shapes only): a tensor made without the sim's
    # device would land on the CPU.
    sim = go1_env.sim
    views = {name: torch.zeros_like(getattr(sim, name), device="meta") for name in SIM_VIEWS}
    stand_in = SimpleNamespace(scene=sim.scene, device="meta", num_worlds=NUM_ENVS, **views)
    state = RobotState(stand_in, policy_dt=0.02)
    tensors = [v for v in vars(state).values() if isinstance(v, torch.Tensor)] + list(state.sensors.values())
    assert len(tensors) > 20 and {t.device.type for t in tensors} == {"meta"}
