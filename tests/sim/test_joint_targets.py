"""PD targets and torques against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from locomotion.sim.batched import BatchedSim
from locomotion.sim.joint_targets import JointTargets


def test_targets_are_default_plus_scaled_action():
    targets = JointTargets(torch.tensor([0.1, 0.8, -1.5]), action_scale=0.25, num_envs=2)
    actions = torch.tensor([[0.0, 1.0, -2.0], [4.0, 0.0, 0.4]])
    # q* = q_default + 0.25 a
    expected = torch.tensor([[0.1, 1.05, -2.0], [1.1, 0.8, -1.4]])
    torch.testing.assert_close(targets(actions), expected)


def test_delay_returns_the_action_from_k_steps_ago():
    targets = JointTargets(torch.zeros(1), action_scale=1.0, num_envs=1, min_delay=2, max_delay=2)
    outputs = [targets(torch.tensor([[float(t)]])).item() for t in range(1, 6)]
    # Before two actions have passed, the target is the default pose (0).
    assert outputs == [0.0, 0.0, 1.0, 2.0, 3.0]


def test_delay_is_drawn_per_env_at_reset():
    generator = torch.Generator().manual_seed(0)
    targets = JointTargets(torch.zeros(1), 1.0, num_envs=64, min_delay=0, max_delay=3, generator=generator)
    targets.reset(torch.ones(64, dtype=torch.bool))
    for t in range(1, 5):
        out = targets(torch.full((64, 1), float(t)))
    delays = 4 - out[:, 0]
    assert set(delays.tolist()) == {0.0, 1.0, 2.0, 3.0}


def test_without_a_delay_range_targets_follow_the_action_even_after_resets():
    targets = JointTargets(torch.zeros(1), action_scale=1.0, num_envs=64)
    targets.reset(torch.ones(64, dtype=torch.bool))
    assert (targets(torch.full((64, 1), 2.0)) == 2.0).all()
    assert (targets(torch.full((64, 1), 3.0)) == 3.0).all()


def test_a_delay_of_one_step_returns_the_previous_action():
    targets = JointTargets(torch.zeros(1), action_scale=1.0, num_envs=1, min_delay=1, max_delay=1)
    assert [targets(torch.tensor([[float(t)]])).item() for t in range(1, 4)] == [0.0, 1.0, 2.0]


def test_delays_come_from_the_generator_given():
    def delays(generator: torch.Generator) -> list[float]:
        targets = JointTargets(torch.zeros(1), 1.0, num_envs=32, max_delay=3, generator=generator)
        targets.reset(torch.ones(32, dtype=torch.bool))
        torch.rand(100)  # the global generator moves on in between: it must not matter
        return [targets(torch.full((32, 1), float(t)))[:, 0].tolist() for t in range(1, 5)][-1]

    assert delays(torch.Generator().manual_seed(7)) == delays(torch.Generator().manual_seed(7))
    assert delays(torch.Generator().manual_seed(7)) != delays(torch.Generator().manual_seed(8))


def test_bad_delay_range_is_rejected():
    with pytest.raises(ValueError, match="min_delay"):
        JointTargets(torch.zeros(1), 1.0, num_envs=1, min_delay=2, max_delay=1)


def test_actuator_torque_is_clipped_pd(go1_scene, device):
    """τ = clip(kp (q* − q) − kd q̇, ±τmax) with Go1's kp 35, kd 0.5, limits 23.7 / 35.55 N·m."""
    sim = BatchedSim(go1_scene, num_worlds=1, device=device, decimation=1)
    qpos = torch.tensor(go1_scene.home_qpos, dtype=torch.float32)
    qvel = torch.zeros(go1_scene.model.nv)
    q = torch.tensor(go1_scene.joints.default_pos, dtype=torch.float32)
    # (joint index, q* − q, q̇) -> hand-computed torque
    cases = [
        (0, 0.2, 1.0, 35 * 0.2 - 0.5 * 1.0),  # 6.5 N·m, inside the limit
        (1, 1.0, 0.0, 23.7),  # 35 N·m clipped to the thigh's 23.7
        (2, -2.0, 0.0, -35.55),  # −70 N·m clipped to the calf's −35.55
        (5, 0.5, -4.0, 35 * 0.5 + 0.5 * 4.0),  # 19.5 N·m
    ]
    targets = q.clone()
    for joint, error, velocity, _ in cases:
        targets[joint] = q[joint] + error
        qvel[go1_scene.joint_dof_adr[joint]] = velocity
    sim.reset(torch.tensor([True], device=device), qpos[None].to(device), qvel[None].to(device))
    sim.ctrl.copy_(targets[None])
    sim.step()  # actuator_force is computed from the state at the start of the step
    force = sim.actuator_force[0].cpu().numpy()
    for joint, _, _, torque in cases:
        np.testing.assert_allclose(force[joint], torque, rtol=1e-5, atol=1e-5)
