"""The bundled robots against the real ones, and standing under PD with no policy."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from locomotion.rotations import tilt
from locomotion.sim.batched import BatchedSim
from locomotion.sim.scene import SPAWN_CLEARANCE, geom_z_extent

# Published figures: total mass (kg) and standing height (m, floor to the top of the robot).
# Go1: 12 kg and 645 × 280 × 400 mm standing (Unitree's Go1 spec). G1: 35 kg and 1320 mm
# standing (Unitree's G1 spec).
REAL_ROBOTS = {"go1": (12.0, 0.400), "g1": (35.0, 1.32)}


def _standing_top(scene) -> float:
    """Highest point of any geom at the home pose, with the feet on the ground."""
    data = mujoco.MjData(scene.model)
    data.qpos[:] = scene.home_qpos
    mujoco.mj_kinematics(scene.model, data)
    robot_geoms = [g for g in range(scene.model.ngeom) if scene.model.geom_bodyid[g] != 0]
    return max(geom_z_extent(scene.model, data, g)[1] for g in robot_geoms) - SPAWN_CLEARANCE


def test_mass_and_height_match_the_real_robot(robot_scene):
    mass, height = REAL_ROBOTS[robot_scene.robot.name]
    assert robot_scene.model.body_mass.sum() == pytest.approx(mass, rel=0.05)
    assert _standing_top(robot_scene) == pytest.approx(height, rel=0.05)


def test_stands_for_five_seconds_under_pd(robot_scene):
    sim = BatchedSim(robot_scene, num_worlds=2, device="cpu")
    sim.ctrl.copy_(torch.tensor(robot_scene.joints.default_pos, dtype=torch.float32).expand(2, -1))
    policy_dt = robot_scene.model.opt.timestep * sim.decimation
    for _ in range(round(5.0 / policy_dt)):
        sim.step()
    start_height = robot_scene.home_qpos[2]
    base_height = sim.qpos[:, 2].numpy()
    assert np.all(base_height > 0.9 * start_height), base_height
    assert (tilt(sim.qpos[:, 3:7]) < 0.1).all()
    assert not sim.faults().any()


def test_only_feet_touch_the_ground_when_standing(robot_scene):
    sim = BatchedSim(robot_scene, num_worlds=1, device="cpu")
    sim.ctrl.copy_(torch.tensor(robot_scene.joints.default_pos, dtype=torch.float32)[None])
    for _ in range(50):
        sim.step()
    feet, falls = robot_scene.sensors["foot_contact"], robot_scene.sensors["fall_contact"]
    foot_found = sim.sensordata[0, feet.adr : feet.stop].reshape(feet.count, feet.width)[:, 0]
    assert (foot_found > 0).all()
    assert (sim.sensordata[0, falls.adr : falls.stop] == 0).all()


def test_self_collision_is_off(robot_scene):
    model = robot_scene.model
    robot = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]
    for a in robot:
        for b in robot:
            assert not (model.geom_contype[a] & model.geom_conaffinity[b]), (a, b)
