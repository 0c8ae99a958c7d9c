"""Geoms as viser meshes: part poses against C MuJoCo's geom poses, layouts and heightfield meshes by hand."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from locomotion.config import load_task
from locomotion.errors import UserInputError
from locomotion.robot import load_robot
from locomotion.sim.scene import build_scene
from locomotion.terrain.grid import generate
from locomotion.viewer.scene import (
    foot_anchors,
    heightfield_mesh,
    part_poses,
    robot_offsets,
    robot_parts,
    robot_size,
)


def _posed(model: mujoco.MjModel, seed: int) -> mujoco.MjData:
    """The model in a random pose, with C MuJoCo's kinematics."""
    data = mujoco.MjData(model)
    rng = np.random.default_rng(seed)
    data.qpos[:] = model.qpos0 + rng.normal(0.0, 0.3, model.nq)
    data.qpos[3:7] /= np.linalg.norm(data.qpos[3:7])
    mujoco.mj_kinematics(model, data)
    return data


def test_parts_sit_where_mujoco_puts_their_geoms(robot_scene):
    model = robot_scene.model
    data = _posed(model, seed=1)
    parts = robot_parts(model)
    drawn = np.concatenate([p.geom for p in parts.values()])
    # Every visible robot geom is drawn: once, or as 3 parts (cylinder and end spheres) for a capsule.
    visible = [g for g in range(model.ngeom) if model.geom_bodyid[g] and model.geom_group[g] < 3]
    capsule = mujoco.mjtGeom.mjGEOM_CAPSULE
    assert sorted(drawn) == sorted(
        g for g in visible for _ in range(3 if model.geom_type[g] == capsule else 1)
    )

    for kind, p in parts.items():
        pos, quat = part_poses(p, data.xpos[None].astype(np.float32), data.xquat[None].astype(np.float32))
        rot = np.zeros((len(quat), 9))
        for i, q in enumerate(quat.astype(np.float64)):
            mujoco.mju_quat2Mat(rot[i], q)
        np.testing.assert_allclose(rot, data.geom_xmat[p.geom], atol=1e-6)
        # In the geom frame, a part is at the geom's centre, or (a capsule's end) half its length up or down.
        local = np.einsum("pji,pj->pi", rot.reshape(-1, 3, 3), pos - data.geom_xpos[p.geom])
        expected = np.zeros_like(local)
        if kind == "sphere":
            expected[:, 2] = np.where(model.geom_type[p.geom] == capsule, model.geom_size[p.geom, 1], 0.0)
        np.testing.assert_allclose(np.abs(local), expected, atol=1e-6)


def test_a_robot_whose_meshes_were_dropped_is_drawn_by_its_collision_geoms(quad_scene):
    model = quad_scene.model  # visual_meshes = "drop": only the group-3 collision geoms remain
    drawn = set(np.concatenate([p.geom for p in robot_parts(model).values()]))
    colliding = {g for g in range(model.ngeom) if model.geom_bodyid[g] and model.geom_conaffinity[g]}
    assert len(colliding) == 17 and drawn == colliding


def test_foot_markers_sit_on_foot_geoms(quad_scene):
    model = quad_scene.model
    bodies, offsets = foot_anchors(model, ["FR", "RL"])  # geoms 0.213 m down their calves
    assert [model.body(b).name for b in bodies] == ["FR_calf", "RL_calf"]
    np.testing.assert_allclose(offsets, [[0, 0, -0.213]] * 2, atol=1e-7)


def test_a_mesh_geom_is_refused_by_name():
    model = mujoco.MjModel.from_xml_string(
        """<mujoco><asset><mesh name="tetra" vertex="0 0 0 1 0 0 0 1 0 0 0 1"/></asset><worldbody>
        <body><freejoint/><geom name="shell" type="mesh" mesh="tetra"/></body></worldbody></mujoco>"""
    )
    with pytest.raises(UserInputError, match="geom 'shell' is a mesh"):
        robot_parts(model)


def test_flat_robots_spread_on_a_grid_centred_on_the_origin(go1_scene):
    offsets = robot_offsets(go1_scene.model, 4)
    spacing = 3.2 * robot_size(go1_scene.model)
    expected = np.array([[1, -1, 0], [1, 1, 0], [-1, -1, 0], [-1, 1, 0]]) * spacing / 2
    np.testing.assert_allclose(offsets, expected, rtol=1e-6)


def test_a_heightfield_mesh_follows_mujocos_layout():
    heights = np.array([[0.0, 0.1, 0.2], [0.3, 0.4, 0.5]])  # rows along y, columns along x
    vertices, faces = heightfield_mesh(heights, x=np.array([-1.0, 0.0, 1.0]), y=np.array([-0.5, 0.5]))
    np.testing.assert_allclose(vertices[2], [1.0, -0.5, 0.2])  # row 0, last column: +x, −y
    np.testing.assert_allclose(vertices[3], [-1.0, 0.5, 0.3])  # row 1, first column: −x, +y
    assert faces.shape == (2 * 1 * 2, 3)
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    assert (np.cross(b - a, c - a)[:, 2] > 0).all()  # every face is seen from above


def test_on_terrain_robots_keep_their_size_and_their_own_places(go1_scene):
    task = load_task("go1-rough")
    rough = build_scene(load_robot(task.robot), terrain=generate(task.terrain)).model
    assert robot_size(rough) == pytest.approx(robot_size(go1_scene.model))
    assert rough.stat.extent > 50 * robot_size(rough)  # the heightfield's, not the robot's
    assert not robot_offsets(rough, 3).any()  # the envs already stand on tiles of their own
