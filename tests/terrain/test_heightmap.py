"""Bilinear height sampling against exact heights, and against MuJoCo's own heightfield."""

from __future__ import annotations

import mujoco
import numpy as np
import torch

from locomotion.config import TerrainConfig
from locomotion.robot import load_robot
from locomotion.sim.scene import GROUND, build_scene, compile_xml
from locomotion.terrain.grid import Terrain, generate
from locomotion.terrain.heightmap import HeightMap


def small_terrain() -> Terrain:
    heights = np.array([[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]], dtype=np.float32)  # rows along y
    return Terrain(
        heights, resolution=0.5, origin=(1.0, 2.0), tile_size=1.0, num_levels=1, column_types=("flat",)
    )


def test_exact_at_nodes_and_linear_between():
    heightmap = HeightMap(small_terrain(), "cpu")
    nodes = torch.tensor([[1.0, 2.0], [1.5, 2.0], [2.0, 2.5], [1.0, 2.5]])  # (x, y)
    torch.testing.assert_close(heightmap.sample(nodes), torch.tensor([0.0, 1.0, 5.0, 3.0]))
    middles = torch.tensor([[1.25, 2.0], [1.0, 2.25], [1.25, 2.25], [1.75, 2.25]])
    # along x: (0+1)/2; along y: (0+3)/2; cell centres: (0+1+3+4)/4 and (1+2+4+5)/4
    torch.testing.assert_close(heightmap.sample(middles), torch.tensor([0.5, 1.5, 2.0, 3.0]))
    # beyond the edges the nearest edge height holds
    torch.testing.assert_close(
        heightmap.sample(torch.tensor([[-5.0, -5.0], [9.0, 9.0]])), torch.tensor([0.0, 5.0])
    )
    assert heightmap.sample(torch.zeros(4, 7, 2)).shape == (4, 7)


def test_each_cell_interpolates_its_own_corners_up_to_the_far_edge():
    tent = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0], [2.0, 3.0, 2.0]], dtype=np.float32)  # bends at both
    terrain = Terrain(
        tent, resolution=1.0, origin=(0.0, 0.0), tile_size=3.0, num_levels=1, column_types=("flat",)
    )
    points = torch.tensor([[1.5, 0.0], [2.0, 0.0], [0.0, 1.5], [1.5, 1.5]])  # in the last column and row
    torch.testing.assert_close(HeightMap(terrain, "cpu").sample(points), torch.tensor([0.5, 0.0, 1.0, 1.5]))


def test_its_tensors_live_on_the_device_asked_for():
    # "meta" tensors hold shapes only; one made without the device would land on the CPU
    heightmap = HeightMap(small_terrain(), "meta")
    held = [v for v in vars(heightmap).values() if isinstance(v, torch.Tensor)]
    sampled = heightmap.sample(torch.zeros(5, 2, device="meta"))
    assert len(held) == 2 and {t.device.type for t in [*held, sampled]} == {"meta"}


def test_matches_mujocos_heightfield():
    terrain = generate(
        TerrainConfig(kind="grid", num_levels=2, num_cols=2, proportions={"stairs_up": 1, "wave": 1})
    )
    scene = build_scene(load_robot("go1"), terrain=terrain)
    model = compile_xml(scene.xml, terrain.heights)  # rebuilt from the text, as a replay does
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    rng = np.random.default_rng(0)
    points = rng.uniform([0.5, 0.5], [15.5, 15.5], size=(50, 2))
    ground = np.array([model.geom(GROUND).id])
    hits = []
    for x, y in points:
        geomid = np.zeros(1, np.int32)
        distance = mujoco.mj_ray(
            model, data, np.array([x, y, 10.0]), np.array([0, 0, -1.0]), None, 1, -1, geomid
        )
        assert geomid[0] == ground[0]
        hits.append(10.0 - distance)
    sampled = HeightMap(terrain, "cpu").sample(torch.tensor(points, dtype=torch.float32)).numpy()
    # MuJoCo triangulates each cell; bilinear differs from it by at most the cell's twist.
    np.testing.assert_allclose(sampled, hits, atol=0.02)
