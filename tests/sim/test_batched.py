"""The batched simulator against C MuJoCo, and its reset, randomization, graphs and faults."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from locomotion.errors import UserInputError
from locomotion.sim import batched
from locomotion.sim.batched import BatchedSim

NUM_WORLDS = 4


def _random_targets(scene, generator, n):
    default = torch.tensor(scene.joints.default_pos, dtype=torch.float32)
    return default + 0.3 * (2 * torch.rand(n, len(default), generator=generator) - 1)


def _stepped_beside_c_mujoco(scene, device, decimation, steps, seed):
    """A BatchedSim and one C MuJoCo MjData per world from the home pose, stepped under the same
    random PD targets; yields (sim, world, its MjData) after each step."""
    sim = BatchedSim(scene, NUM_WORLDS, device=device, decimation=decimation)
    datas = [mujoco.MjData(scene.model) for _ in range(NUM_WORLDS)]
    for data in datas:
        data.qpos[:] = scene.home_qpos
    generator = torch.Generator().manual_seed(seed)
    for _ in range(steps):
        targets = _random_targets(scene, generator, NUM_WORLDS)
        sim.ctrl.copy_(targets)
        sim.step()
        for w, data in enumerate(datas):
            data.ctrl[:] = targets[w].numpy()
            mujoco.mj_step(scene.model, data, decimation)
            yield sim, w, data


def test_matches_c_mujoco_under_random_pd_targets(robot_scene, device):
    """50 steps of random PD targets: Warp (float32) stays on C MuJoCo's (float64) trajectory."""
    worst = 0.0
    for sim, w, data in _stepped_beside_c_mujoco(robot_scene, device, decimation=1, steps=50, seed=0):
        qpos, qvel = sim.qpos[w].cpu().numpy(), sim.qvel[w].cpu().numpy()
        np.testing.assert_allclose(qpos, data.qpos, atol=2e-4)
        np.testing.assert_allclose(qvel, data.qvel, atol=2e-2)
        worst = max(worst, float(np.abs(qpos - data.qpos).max()))
    assert worst > 0  # the comparison really ran on two engines


def test_sensors_after_a_decimated_step_are_c_mujocos_after_its_last_substep(robot_scene, device):
    """Sensors are skipped in all but a step's last substep: what they read after it (foot contacts
    and forces, foot positions and velocities, fall contacts) is what C MuJoCo's sensors read after
    the same substeps, each computing them."""
    contact = robot_scene.sensors["foot_contact"]
    found = slice(contact.adr, contact.stop, contact.width)
    # float32 against float64: within 5e-3 on the CPU; the GPU sums contact forces in other orders
    tolerance = {"atol": 5e-3, "rtol": 1e-3} if device == "cpu" else {"atol": 0.05, "rtol": 0.01}
    for sim, w, data in _stepped_beside_c_mujoco(robot_scene, device, decimation=4, steps=10, seed=3):
        sensors = sim.sensordata[w].cpu().numpy()
        np.testing.assert_allclose(sensors, data.sensordata, **tolerance)
        np.testing.assert_array_equal(sensors[found], data.sensordata[found])
    assert (sim.sensordata[:, found] > 0).any()  # the feet touched the ground: forces were compared


def test_graph_replay_equals_direct_stepping_with_targets_changed_in_place(go1_scene, device):
    graphed = BatchedSim(go1_scene, NUM_WORLDS, device=device)
    direct = BatchedSim(go1_scene, NUM_WORLDS, device=device, graph=False)
    generator = torch.Generator().manual_seed(1)
    for _ in range(20):
        targets = _random_targets(go1_scene, generator, NUM_WORLDS)
        graphed.ctrl.copy_(targets)  # written in place between replays: the graph must see it
        direct.ctrl.copy_(targets)
        graphed.step()
        direct.step()
    # Bit-equal on the CPU; on the GPU the contact solver's float sums are ordered nondeterministically.
    exact = device == "cpu"
    torch.testing.assert_close(graphed.qpos, direct.qpos, rtol=0, atol=0 if exact else 1e-4)
    torch.testing.assert_close(graphed.qvel, direct.qvel, rtol=0, atol=0 if exact else 1e-2)
    # Different targets really moved the robots differently, so the targets were honoured.
    assert (graphed.qpos[0] - graphed.qpos[1]).abs().max() > 1e-3


def test_masked_reset_changes_only_masked_worlds(go1_scene, device):
    sim = BatchedSim(go1_scene, NUM_WORLDS, device=device)
    generator = torch.Generator().manual_seed(2)
    for _ in range(10):
        sim.ctrl.copy_(_random_targets(go1_scene, generator, NUM_WORLDS))
        sim.step()
    before_qpos, before_qvel, before_xpos = sim.qpos.clone(), sim.qvel.clone(), sim.xpos.clone()
    new_qpos = torch.tensor(go1_scene.home_qpos, dtype=torch.float32, device=device).repeat(NUM_WORLDS, 1)
    new_qpos[:, 0] = 5.0  # move the base 5 m along x
    mask = torch.tensor([False, True, False, True], device=device)
    sim.reset(mask, new_qpos)
    kept = ~mask
    torch.testing.assert_close(sim.qpos[kept], before_qpos[kept], rtol=0, atol=0)
    torch.testing.assert_close(sim.qvel[kept], before_qvel[kept], rtol=0, atol=0)
    torch.testing.assert_close(sim.xpos[kept], before_xpos[kept], rtol=0, atol=0)
    torch.testing.assert_close(sim.qpos[mask], new_qpos[mask])
    assert (sim.qvel[mask] == 0).all()
    # Kinematics were recomputed: the base body sits where qpos puts it.
    base = go1_scene.base_body
    torch.testing.assert_close(sim.xpos[mask, base], new_qpos[mask, :3])


def test_friction_differs_per_world_and_changes_sliding(go1_scene, device):
    sim = BatchedSim(go1_scene, 2, device=device)
    sim.geom_friction[0, :, 0] = 0.05
    sim.geom_friction[1, :, 0] = 1.0
    assert sim.geom_friction[0, 0, 0] != sim.geom_friction[1, 0, 0]
    qvel = torch.zeros(2, go1_scene.model.nv, device=device)
    qvel[:, 0] = 2.0  # the standing robot is thrown forward at 2 m/s
    home = torch.tensor(go1_scene.home_qpos, dtype=torch.float32, device=device).repeat(2, 1)
    sim.reset(torch.ones(2, dtype=torch.bool, device=device), home, qvel)
    sim.ctrl.copy_(torch.tensor(go1_scene.joints.default_pos, dtype=torch.float32).expand(2, -1))
    for _ in range(25):
        sim.step()
    slippery, grippy = sim.qpos[0, 0].item(), sim.qpos[1, 0].item()
    assert slippery > grippy + 0.1, (slippery, grippy)


def test_base_mass_differs_per_world_and_loads_the_feet(go1_scene, device):
    sim = BatchedSim(go1_scene, 2, device=device)
    base = go1_scene.base_body
    nominal = go1_scene.model.body_mass.sum()
    sim.body_mass[1, base] += 3.0
    home = torch.tensor(go1_scene.home_qpos, dtype=torch.float32, device=device).repeat(2, 1)
    sim.reset(torch.ones(2, dtype=torch.bool, device=device), home)  # refreshes the derived fields
    sim.ctrl.copy_(torch.tensor(go1_scene.joints.default_pos, dtype=torch.float32).expand(2, -1))
    for _ in range(100):
        sim.step()
    block = go1_scene.sensors["foot_contact"]
    forces = sim.sensordata[:, block.adr : block.stop].reshape(2, block.count, block.width)[..., 1:]
    # At rest the feet carry the weight: |Σ F| = m g.
    weight = forces.sum(dim=1).norm(dim=-1)
    gravity = 9.81
    np.testing.assert_allclose(weight.cpu().numpy(), [nominal * gravity, (nominal + 3) * gravity], rtol=0.02)
    assert sim.qpos[1, 2] < sim.qpos[0, 2]  # the heavier robot sags lower


def test_faults_flag_non_finite_worlds(go1_scene, device):
    sim = BatchedSim(go1_scene, 3, device=device)
    assert not sim.faults().any()
    sim.qvel[1, 7] = float("nan")
    sim.step()
    assert sim.faults().tolist() == [False, True, False]


def test_faults_flag_worlds_whose_constraint_rows_overflowed_until_their_reset(
    go1_scene, device, monkeypatch
):
    # Room for 20 constraint rows a world: a Go1 in the air has 12 (joint limits), one standing 28.
    sizes = batched.buffer_sizes
    monkeypatch.setattr(batched, "buffer_sizes", lambda mjm, model: (sizes(mjm, model)[0], 20))
    sim = BatchedSim(go1_scene, 3, device=device)
    home = torch.tensor(go1_scene.home_qpos, dtype=torch.float32, device=device).repeat(3, 1)
    home[0, 2] += 1.0  # world 0 starts 1 m up
    sim.reset(torch.ones(3, dtype=torch.bool, device=device), home)
    sim.step()
    assert sim.faults().tolist() == [False, True, True]  # finite, but the standing ones overflowed
    assert torch.isfinite(sim.qpos).all()
    sim.reset(torch.tensor([False, True, False], device=device), home)
    assert sim.faults().tolist() == [False, False, True]  # a reset clears the world's flag


def test_invalid_sizes_are_rejected(go1_scene):
    with pytest.raises(
        UserInputError, match=r"worlds \(--num-envs\) and sim.decimation must be >= 1, got 0, 4"
    ):
        BatchedSim(go1_scene, 0, device="cpu")
