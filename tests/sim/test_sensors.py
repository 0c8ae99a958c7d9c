"""The sensor table: every row's sensors exist in a built scene, one per part, as wide as the row says."""

from __future__ import annotations

import pytest

from locomotion.sim.sensors import SENSORS, sensor_name


@pytest.mark.parametrize("scene_name", ["go1_scene", "quad_scene"])  # quad: no undesired-contact bodies
def test_each_row_is_one_block_of_a_sensor_per_part(scene_name, request):
    scene = request.getfixturevalue(scene_name)
    model = scene.model
    assert list(scene.sensors) == [row.name for row in SENSORS]
    for row in SENSORS:
        parts = getattr(scene.robot, row.parts)  # the descriptor's names, in its order
        block = scene.sensors[row.name]
        assert (block.count, block.width) == (len(parts), row.width), row.name
        for i, part in enumerate(parts):
            sensor = model.sensor(sensor_name(row.name, part))
            assert sensor.type[0] == row.type and sensor.dim[0] == row.width, sensor.name
            assert sensor.adr[0] == block.adr + i * row.width, sensor.name


def test_a_robot_without_undesired_contact_bodies_gets_an_empty_block(quad_scene):
    assert quad_scene.robot.undesired_contact_bodies == ()
    block = quad_scene.sensors["undesired_contact"]
    assert (block.count, block.stop - block.adr) == (0, 0)
