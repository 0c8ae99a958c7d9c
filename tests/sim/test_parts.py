"""Feet that are geoms or sites: what the scene's sensors read of them, in C MuJoCo and in the batched
simulator."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from locomotion.robot import load_robot
from locomotion.sim.batched import BatchedSim
from locomotion.sim.scene import build_scene
from tests.test_robot import USER_DESCRIPTOR, write_user_robot

FOOT_RADIUS = 0.022  # the quad's foot spheres (tests/robots/quad/quad.xml)


def test_foot_geoms_inside_the_calves_carry_contact_position_and_force(quad_scene):
    feet = ("FR", "FL", "RR", "RL")
    assert [(p.name, p.kind) for p in quad_scene.feet] == [(f, "geom") for f in feet]
    model = quad_scene.model
    data = mujoco.MjData(model)
    data.qpos[:] = quad_scene.home_qpos
    mujoco.mj_forward(model, data)
    block = quad_scene.sensors["foot_pos"]
    np.testing.assert_allclose(
        data.sensordata[block.adr : block.stop].reshape(4, 3),
        data.geom_xpos[[model.geom(f).id for f in feet]],
    )
    sim = BatchedSim(quad_scene, num_worlds=1, device="cpu")
    sim.ctrl.copy_(torch.tensor(quad_scene.joints.default_pos, dtype=torch.float32)[None])
    for _ in range(50):  # 1 s standing under PD
        sim.step()
    contact, pos, falls = (quad_scene.sensors[k] for k in ("foot_contact", "foot_pos", "fall_contact"))
    found = sim.sensordata[0, contact.adr : contact.stop].reshape(4, 4)
    assert (found[:, 0] > 0).all()
    assert (sim.sensordata[0, falls.adr : falls.stop] == 0).all()
    # the spheres' centres, less than a radius above the ground (the file's soft solimp lets them sink
    # 16 mm), not the calves' centres of mass (7 cm up)
    heights = sim.sensordata[0, pos.adr : pos.stop].reshape(4, 3)[:, 2]
    assert ((heights > 0) & (heights < FOOT_RADIUS)).all(), heights
    # standing still, the feet push down on the ground with the weight: 12.764 kg · 9.81 m/s² = 125.2 N
    assert found[:, 3].sum().item() == pytest.approx(-12.764 * 9.81, rel=0.05)


def test_a_site_foot_reads_the_contacts_inside_it_at_its_centre(tmp_path):
    descriptor = USER_DESCRIPTOR.replace(
        'feet = ["left_foot", "right_foot"]', 'feet = ["left_sole", "right_foot"]'
    )
    path = write_user_robot(tmp_path, descriptor)
    mjcf = tmp_path / "biped.xml"
    sole = '<site name="left_sole" pos="0.01 0 -0.03" size="0.02"/>'
    left_foot = '<body name="left_foot" pos="0 0 -0.42">'
    mjcf.write_text(mjcf.read_text().replace(left_foot, left_foot + sole))
    scene = build_scene(load_robot(path))
    model = scene.model
    assert [(p.name, p.kind) for p in scene.feet] == [("left_sole", "site"), ("right_foot", "body")]
    data = mujoco.MjData(model)
    data.qpos[:] = scene.home_qpos
    data.qpos[2] -= 0.004  # both feet 2 mm into the ground
    mujoco.mj_forward(model, data)
    block = scene.sensors["foot_contact"]
    # the left contact's point, 1 mm above the bottom of the foot sphere, lies 1 cm from the sole's
    # centre: inside its 2 cm sphere
    assert list(data.sensordata[block.adr : block.stop : block.width]) == [1, 1]
    pos_block = scene.sensors["foot_pos"]
    pos = data.sensordata[pos_block.adr : pos_block.stop].reshape(2, 3)
    np.testing.assert_allclose(pos[0], data.site_xpos[model.site("left_sole").id])
    np.testing.assert_allclose(pos[1], data.xipos[model.body("right_foot").id])  # a body: its COM
