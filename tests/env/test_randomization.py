"""Domain randomization: the ranges each reset draws from, written into the per-world model fields,
and what those fields then do to the physics (PD torques, the base's centre of mass)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
import warp as wp

from locomotion.config import RandomizationConfig
from locomotion.env.randomization import Randomizer
from locomotion.sim.batched import BatchedSim

N = 16


@pytest.fixture
def sim(go1_scene) -> BatchedSim:
    """A fresh one per test: randomizers read the nominal values from it."""
    return BatchedSim(go1_scene, N, device="cpu", decimation=1)


def _home(sim: BatchedSim) -> torch.Tensor:
    return torch.as_tensor(sim.scene.home_qpos, dtype=torch.float32).expand(sim.num_worlds, -1)


def test_each_reset_draws_every_parameter_per_world_within_its_range(sim):
    scene, base = sim.scene, sim.scene.base_body
    kp = torch.as_tensor(scene.joints.kp, dtype=torch.float32)
    kd = torch.as_tensor(scene.joints.kd, dtype=torch.float32)
    nominal_com = torch.as_tensor(scene.model.body_ipos[base], dtype=torch.float32)
    nominal_mass = float(scene.model.body_mass[base])
    randomizer = Randomizer(RandomizationConfig(), sim, torch.Generator().manual_seed(0))
    randomizer.on_reset(torch.ones(N, dtype=torch.bool))

    # Gains: one kp scale and one kd scale per world, each in [0.9, 1.1], shared by its joints.
    kp_scale = sim.actuator_gainprm[:, :, 0] / kp  # [N, nj]
    kd_scale = -sim.actuator_biasprm[:, :, 2] / kd
    for scale in (kp_scale, kd_scale):
        torch.testing.assert_close(scale, scale[:, :1].expand_as(scale))
        assert scale.min() >= 0.9 - 1e-6 and scale.max() <= 1.1 + 1e-6
        assert scale[:, 0].max() - scale[:, 0].min() > 0.1  # 16 draws spread over the range
    assert not torch.allclose(kp_scale[:, 0], kd_scale[:, 0])  # drawn apart
    # τ = kp q* − kp q − kd q̇: the bias's position gain is −kp of the same world
    torch.testing.assert_close(sim.actuator_biasprm[:, :, 1], -sim.actuator_gainprm[:, :, 0])

    # Base COM: the nominal one offset by U(±0.02) m per axis; base mass: nominal + U(−1, 2) kg.
    offset = sim.body_ipos[:, base] - nominal_com  # [N, 3]
    assert offset.abs().max() <= 0.02 + 1e-6 and offset.abs().max() > 0.015
    assert offset.std(dim=0).min() > 0.005  # every axis varies across worlds
    added = sim.body_mass[:, base] - nominal_mass
    assert added.min() >= -1.0 - 1e-5 and added.max() <= 2.0 + 1e-5 and added.std() > 0.3
    # Friction: one draw per world in [0.4, 1.25], for every geom.
    friction = sim.geom_friction[:, :, 0]
    torch.testing.assert_close(friction, friction[:, :1].expand_as(friction))
    assert friction.min() >= 0.4 and friction.max() <= 1.25 and friction[:, 0].std() > 0.1


def test_drawn_gains_set_the_pd_torque_and_unmasked_worlds_keep_theirs(sim):
    """τ = kp (q* − q) − kd q̇ with the gains of each world: Go1's kp 35, kd 0.5, here scaled 1.2 and 2."""
    cfg = RandomizationConfig(kp_scale=(1.2, 1.2), kd_scale=(2.0, 2.0), friction=(1.0, 1.0))
    randomizer = Randomizer(cfg, sim, torch.Generator().manual_seed(0))
    randomizer.on_reset(torch.ones(N, dtype=torch.bool))
    nominal = Randomizer(
        RandomizationConfig(kp_scale=(1.0, 1.0), kd_scale=(1.0, 1.0)), sim, torch.Generator()
    )
    nominal.on_reset(torch.arange(N) % 2 == 1)  # odd worlds back to the nominal gains
    scene = sim.scene
    qvel = torch.zeros(N, scene.model.nv)
    qvel[:, scene.joint_dof_adr[0]] = 1.0  # joint 0 turning at 1 rad/s
    sim.reset(torch.ones(N, dtype=torch.bool), _home(sim), qvel)
    targets = torch.as_tensor(scene.joints.default_pos, dtype=torch.float32).repeat(N, 1)
    targets[:, 0] += 0.2  # 0.2 rad ahead of joint 0
    sim.ctrl.copy_(targets)
    sim.step()  # actuator_force is computed from the state at the start of the step
    # even worlds: 1.2 · 35 · 0.2 − 2 · 0.5 · 1 = 7.4 N·m; odd ones: 35 · 0.2 − 0.5 · 1 = 6.5 N·m
    expected = np.where(np.arange(N) % 2 == 0, 7.4, 6.5)
    np.testing.assert_allclose(sim.actuator_force[:, 0].numpy(), expected, rtol=1e-5)


def test_the_drawn_com_moves_the_base_inertial_frame(sim):
    base = sim.scene.base_body
    Randomizer(RandomizationConfig(), sim, torch.Generator().manual_seed(1)).on_reset(
        torch.ones(N, dtype=torch.bool)
    )
    sim.reset(torch.ones(N, dtype=torch.bool), _home(sim))  # upright: the body frame is the world's
    xipos = wp.to_torch(sim.data.xipos)  # [N, nbody, 3], the COM of each body, from the kinematics
    torch.testing.assert_close(xipos[:, base] - sim.xpos[:, base], sim.body_ipos[:, base], atol=1e-6, rtol=0)
    assert (xipos[:, base, 0] - xipos[0, base, 0]).abs().max() > 0.01  # and it differs across worlds


def test_only_the_worlds_reset_draw_new_parameters(sim):
    scene, base = sim.scene, sim.scene.base_body
    before = [f.clone() for f in (sim.geom_friction, sim.body_mass, sim.body_ipos, sim.actuator_gainprm)]
    before.append(sim.actuator_biasprm.clone())
    mask = torch.arange(N) < N // 2
    Randomizer(RandomizationConfig(), sim, torch.Generator().manual_seed(2)).on_reset(mask)
    after = (sim.geom_friction, sim.body_mass, sim.body_ipos, sim.actuator_gainprm, sim.actuator_biasprm)
    for old, new in zip(before, after, strict=True):
        assert torch.equal(old[~mask], new[~mask])  # the others keep theirs (the nominal ones here)
        assert (old[mask] != new[mask]).any()
    assert (sim.body_mass[mask, base] != float(scene.model.body_mass[base])).all()
    # With randomization off nothing changes.
    values = [f.clone() for f in after]
    Randomizer(RandomizationConfig(enabled=False), sim, torch.Generator()).on_reset(
        torch.ones(N, dtype=torch.bool)
    )
    assert all(torch.equal(old, new) for old, new in zip(values, after, strict=True))


def test_start_states_face_a_random_yaw_at_their_origin_with_noise_when_randomized(sim):
    scene = sim.scene
    home = torch.as_tensor(scene.home_qpos, dtype=torch.float32)
    joints = torch.as_tensor(scene.joint_qpos_adr)
    origins = torch.tensor([[8.0, 4.0, 0.5]]).repeat(N, 1)
    cfg = RandomizationConfig(joint_pos_noise=0.1, base_velocity_noise=0.3)
    qpos, qvel = Randomizer(cfg, sim, torch.Generator().manual_seed(3)).start_state(origins)
    torch.testing.assert_close(qpos[:, :3], home[:3] + origins)
    quat = qpos[:, 3:7]  # a rotation about z alone, by yaws spread over (−π, π)
    assert (quat[:, 1:3] == 0).all()
    torch.testing.assert_close(quat.norm(dim=1), torch.ones(N))
    yaws = 2 * torch.atan2(quat[:, 3], quat[:, 0])
    assert yaws.max() - yaws.min() > math.pi
    noise = qpos[:, joints] - home[joints]  # U(±0.1) rad per joint
    assert noise.abs().max() <= 0.1 + 1e-6 and noise.abs().max() > 0.08 and noise.std() > 0.03
    assert qvel[:, :6].abs().max() <= 0.3 + 1e-6 and qvel[:, :6].std() > 0.1  # U(±0.3) base velocity
    assert (qvel[:, 6:] == 0).all()
    qpos, qvel = Randomizer(RandomizationConfig(enabled=False), sim, torch.Generator()).start_state(origins)
    torch.testing.assert_close(qpos[:, joints], home[joints].expand(N, -1))
    assert (qvel == 0).all()


def test_pushes_kick_only_the_worlds_whose_timer_ran_out_and_draw_their_next_time(sim):
    cfg = RandomizationConfig(push_interval_s=(1.0, 2.0), push_velocity=0.5)
    randomizer = Randomizer(cfg, sim, torch.Generator().manual_seed(4))
    timers = randomizer._push_timer
    assert timers.min() >= 1.0 and timers.max() <= 2.0 and timers.std() > 0.1
    timers[: N // 2] = 0.01  # half the worlds are due within the next 0.02 s step
    timers[N // 2 :] = 0.5  # the others in 0.5 s
    before = sim.qvel.clone()
    randomizer.push(0.02)
    kick = sim.qvel - before
    assert (kick[: N // 2, :2] != 0).all() and kick[: N // 2, :2].abs().max() <= 0.5
    assert kick[: N // 2, :2].min() < -0.1 and kick[: N // 2, :2].max() > 0.1  # U(±0.5), both ways
    assert (kick[N // 2 :] == 0).all() and (kick[:, 2:] == 0).all()  # only the base's x and y
    assert timers[: N // 2].min() >= 1.0 and timers[: N // 2].max() <= 2.0  # the next push drawn
    torch.testing.assert_close(timers[N // 2 :], torch.full((N // 2,), 0.48))
    # Without pushes nothing moves, and no timer runs.
    quiet = Randomizer(RandomizationConfig(pushes=False), sim, torch.Generator())
    quiet._push_timer.zero_()
    before = sim.qvel.clone()
    quiet.push(0.02)
    assert torch.equal(sim.qvel, before) and (quiet._push_timer == 0).all()


def test_a_single_world_randomizes_too(go1_scene):
    sim = BatchedSim(go1_scene, 1, device="cpu")
    nominal = float(go1_scene.model.body_mass[go1_scene.base_body])
    randomizer = Randomizer(RandomizationConfig(added_base_mass=(1.0, 1.0)), sim, torch.Generator())
    randomizer.on_reset(torch.ones(1, dtype=torch.bool))
    assert sim.body_mass[0, go1_scene.base_body].item() == pytest.approx(nominal + 1.0)
