"""The terrain grid: its layout and border, levels of rising difficulty, column shares, the seed, and
the host-side height lookups (nearest sample, spawn height)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from locomotion.config import TerrainConfig
from locomotion.errors import UserInputError
from locomotion.terrain.grid import Terrain, column_types, generate

RES, N = 0.1, 80  # an 8 m tile


def test_grid_layout_border_and_determinism():
    cfg = TerrainConfig(
        kind="grid",
        num_levels=3,
        num_cols=4,
        border=1.0,
        resolution=RES,
        proportions={"flat": 1, "stairs_up": 1},
    )
    terrain = generate(cfg)
    b = 10  # border samples
    assert terrain.heights.shape == (3 * N + 2 * b, 4 * N + 2 * b) and terrain.heights.dtype == np.float32
    assert terrain.origin == pytest.approx((-0.95, -0.95))  # sample [b, b] is tile (0, 0)'s first centre
    assert terrain.column_types == ("flat", "flat", "stairs_up", "stairs_up")
    heights = terrain.heights
    assert (heights[:b] == 0).all() and (heights[-b:] == 0).all() and (heights[:, :b] == 0).all()
    # Level 2 (the hardest of 3) in a stairs column: its platform is 10 risers of 0.23 m up.
    x, y = terrain.tile_center(level=2, col=3)
    assert terrain.height_at(x, y) == pytest.approx(10 * 0.23)
    assert terrain.height_at(*terrain.tile_center(level=0, col=0)) == 0.0
    np.testing.assert_array_equal(generate(cfg).heights, heights)


def test_the_same_seed_gives_the_same_rough_grid_and_another_seed_another():
    cfg = TerrainConfig(kind="grid", num_levels=1, num_cols=1, proportions={"random_rough": 1.0}, seed=4)
    heights = generate(cfg).heights
    np.testing.assert_array_equal(generate(cfg).heights, heights)
    assert not np.array_equal(generate(dataclasses.replace(cfg, seed=5)).heights, heights)


def test_levels_span_the_level_table_from_easiest_to_hardest():
    def platform_heights(num_levels):
        cfg = TerrainConfig(kind="grid", num_levels=num_levels, num_cols=1, proportions={"stairs_up": 1})
        terrain = generate(cfg)
        return [terrain.height_at(*terrain.tile_center(level, 0)) for level in range(num_levels)]

    assert platform_heights(1) == pytest.approx([10 * 0.05])  # one level: the easiest, 5 cm risers
    assert platform_heights(2) == pytest.approx([10 * 0.05, 10 * 0.23])  # the second is the hardest
    message = "terrain needs at least one level and column, got 0, 1"
    with pytest.raises(UserInputError, match=message):
        generate(TerrainConfig(kind="grid", num_levels=0, num_cols=1))
    with pytest.raises(UserInputError, match="got 1, 0"):
        generate(TerrainConfig(kind="grid", num_levels=1, num_cols=0))


def _terrain(heights: np.ndarray, origin: tuple[float, float]) -> Terrain:
    return Terrain(heights, 0.1, origin, tile_size=2.0, num_levels=1, column_types=("flat",))


def test_height_at_reads_the_nearest_sample_and_holds_the_edge_value_beyond_it():
    heights = np.arange(12.0).reshape(3, 4)  # sample [i, j] at (x, y) = (1 + 0.1 j, -2 + 0.1 i)
    terrain = _terrain(heights, origin=(1.0, -2.0))
    assert terrain.height_at(1.0 + 0.1 * 3 - 0.04, -2.0 + 0.1 * 1 + 0.04) == heights[1, 3]
    assert terrain.height_at(1.0, -2.0) == heights[0, 0]
    assert terrain.height_at(-5.0, -5.0) == heights[0, 0] and terrain.height_at(5.0, 5.0) == heights[2, 3]
    assert terrain.height_at(5.0, -5.0) == heights[0, 3] and terrain.height_at(-5.0, 5.0) == heights[2, 0]


@pytest.mark.parametrize("offset", [(5, 0), (-5, 0), (0, 5), (0, -5), (6, 0), (-6, 0), (0, 6), (0, -6)])
def test_robots_spawn_above_the_highest_ground_within_half_a_metre_of_the_centre(offset):
    # tile centre (1, 1) m; with origin (-0.5, 0) it is sample [10, 15]; 0.5 m is 5 samples
    heights = np.zeros((21, 31))
    heights[10 + offset[0], 15 + offset[1]] = 0.3
    counted = max(map(abs, offset)) <= 5
    origins = _terrain(heights, origin=(-0.5, 0.0)).spawn_origins()
    np.testing.assert_allclose(origins, [[[1.0, 1.0, 0.3 if counted else 0.0]]])


def test_column_shares_follow_the_proportions_and_names_are_checked():
    cfg = TerrainConfig(kind="grid", num_cols=10, proportions={"flat": 0.2, "wave": 0.8})
    assert column_types(cfg).count("wave") == 8
    with pytest.raises(UserInputError, match=r"Unknown terrain type 'stairs'. Did you mean 'stairs_up'"):
        column_types(TerrainConfig(kind="grid", proportions={"stairs": 1.0}))
    no_flat = TerrainConfig(kind="grid", num_cols=2, proportions={"flat": 0, "wave": 1})
    assert column_types(no_flat) == ("wave", "wave")  # a share of 0 leaves the type out
    for proportions in ({"flat": 0.0}, {"flat": -1.0, "wave": 2.0}):
        message = rf"^terrain.proportions must be non-negative with a positive sum, got {proportions}$"
        with pytest.raises(UserInputError, match=message):
            column_types(TerrainConfig(kind="grid", proportions=proportions))


def test_level_ranges_are_checked_against_the_tile_types():
    def grid(ranges):
        return generate(TerrainConfig(kind="grid", num_levels=2, num_cols=1, level_ranges=ranges))

    assert grid({"flat": {}}).heights.max() == 0  # a type the grid does not use is still checked
    with pytest.raises(UserInputError, match=r"Unknown terrain type 'stair'"):
        grid({"stair": {"step_height": (0.0, 0.1)}})
    with pytest.raises(UserInputError, match=r"Unknown parameter 'terrain.level_ranges.stairs_up.riser'"):
        grid({"stairs_up": {"riser": (0.0, 0.1)}})
    with pytest.raises(
        UserInputError, match=r"^terrain.level_ranges.stairs_up.step_height must be >= 0, got -0.1$"
    ):
        grid({"stairs_up": {"step_height": (-0.1, 0.1)}})
