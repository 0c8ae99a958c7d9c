"""Tile heights at known points: stairs, slopes, platforms, stones, rough ground, obstacles, waves."""

from __future__ import annotations

import math

import numpy as np
import pytest

from locomotion.errors import UserInputError
from locomotion.terrain import tiles

RES, N = 0.1, 80  # an 8 m tile, at the resolution these hand-worked values assume
RNG = np.random.default_rng(0)


def along_x(heights: np.ndarray, distance_from_rim: float) -> float:
    """Height on the tile's middle row, `distance_from_rim` m in from its left edge."""
    return heights[N // 2, int(distance_from_rim / RES)]


def test_stairs_rise_one_step_per_tread():
    riser = 0.14
    stairs = tiles.stairs_up(N, RES, RNG, step_height=riser)
    assert along_x(stairs, 0.05) == 0.0  # the rim
    assert along_x(stairs, 0.35) == pytest.approx(riser)  # first tread begins 0.3 m in
    assert along_x(stairs, 1.25) == pytest.approx(4 * riser)
    assert along_x(stairs, 2.95) == pytest.approx(9 * riser)
    assert along_x(stairs, 4.0) == pytest.approx(10 * riser)  # the central 2 m platform: 3 m / 0.3 m treads
    np.testing.assert_allclose(tiles.stairs_down(N, RES, RNG, step_height=riser), -stairs)
    wide = dict(step_height=riser, step_width=0.5)
    np.testing.assert_allclose(tiles.stairs_down(N, RES, RNG, **wide), -tiles.stairs_up(N, RES, RNG, **wide))


def test_pyramids_and_their_platform_are_centred_on_the_tile():
    for tile in (tiles.stairs_up(N, RES, RNG, step_height=0.1), tiles.slope_up(N, RES, RNG, degrees=10)):
        for mirrored in (tile[::-1], tile[:, ::-1], tile.T):  # the far halves mirror the near ones
            np.testing.assert_allclose(mirrored, tile, atol=1e-12)
    rows, cols = np.nonzero(tiles._platform(N, RES))  # the flat 2 m square robots spawn on
    assert len(rows) == 20 * 20 and (rows.min(), rows.max()) == (cols.min(), cols.max()) == (30, 49)


def test_slopes_have_their_gradient_and_a_flat_top():
    gradient = 0.3  # tan(16.7°)
    slope = tiles.slope_up(N, RES, RNG, degrees=math.degrees(math.atan(gradient)))
    assert (along_x(slope, 2.05) - along_x(slope, 0.05)) / 2.0 == pytest.approx(gradient)
    assert along_x(slope, 3.5) == along_x(slope, 4.5) == pytest.approx(gradient * 3.0)  # platform at 3 m up
    assert slope[0, 0] == pytest.approx(gradient * 0.05)  # the corner sample's centre is 5 cm in
    np.testing.assert_allclose(
        tiles.slope_down(N, RES, RNG, degrees=16.7), -tiles.slope_up(N, RES, RNG, degrees=16.7)
    )


def test_easiest_tiles_are_gentle_and_hardest_are_hard():
    for name in ("slope_up", "stairs_up", "random_rough", "wave", "obstacles"):
        tile = tiles.TILE_TYPES[name]
        easy = np.abs(tile.make(N, RES, np.random.default_rng(1), **tiles.tile_params(name, 0.0))).max()
        hard = np.abs(tile.make(N, RES, np.random.default_rng(1), **tiles.tile_params(name, 1.0))).max()
        assert hard > easy, name


def test_a_tile_type_registers_under_its_name_with_its_level_table(monkeypatch):
    monkeypatch.setattr(tiles, "TILE_TYPES", dict(tiles.TILE_TYPES))  # the real table stays as it was

    def ramp(n, resolution, rng, *, rise: float):
        return np.zeros((n, n))

    assert tiles.register(rise=(0.0, 1.0))(ramp) is ramp
    assert tiles.TILE_TYPES["ramp"] == tiles.TileType(ramp, {"rise": (0.0, 1.0)})


def test_level_tables_interpolate_and_ranges_replace_their_entries():
    assert tiles.tile_params("stepping_stones", 0.25) == pytest.approx({"stone": 1.25, "gap": 0.2})
    assert tiles.tile_params("stairs_up", 0.5, {"step_height": (0.0, 0.1)}) == {"step_height": 0.05}
    assert tiles.tile_params("flat", 1.0) == {}


def test_stepping_stones_sit_over_pits_and_keep_the_platform():
    stones = tiles.stepping_stones(N, RES, RNG, stone=0.5, gap=0.5)
    assert set(np.unique(stones)) == {-1.0, 0.0}
    assert (stones[35:45, 35:45] == 0).all()  # the platform
    # samples 0-5 are a stone (its top 0.5 m from the first centre to the last), 6-9 a pit, 10 a stone
    assert (stones[2, :6] == 0).all() and (stones[2, 6:10] == -1).all() and stones[2, 10] == 0
    message = r"^stepping_stones gap 0.1 m is less than 2 samples of the heightfield's 0.1 m \(set a finer"
    with pytest.raises(UserInputError, match=message + r" terrain.resolution\)$"):
        tiles.stepping_stones(N, RES, RNG, stone=0.5, gap=0.1)


def test_a_raised_box_tops_and_a_sunk_box_opens_at_its_size():
    heights = np.zeros((8, 8))
    tiles.box(heights, 1, 1, 3, 2, 0.2)  # raised: samples 1-4 x 1-3, so the top spans 3 x 2 steps
    assert (heights[1:5, 1:4] == 0.2).all() and heights.sum() == pytest.approx(12 * 0.2)
    heights = np.zeros((8, 8))
    tiles.box(heights, 1, 1, 3, 2, -0.2)  # sunk: samples 2-3 x 2, so the opening spans 3 x 2 steps
    assert (heights[2:4, 2] == -0.2).all() and heights.sum() == pytest.approx(2 * -0.2)


def test_random_rough_interpolates_linearly_between_independent_lattice_draws():
    amplitude = 0.08
    rough = tiles.random_rough(N, RES, np.random.default_rng(3), amplitude=amplitude, spacing=0.3)
    # a lattice point every 3 samples: the two samples between lie 1/3 and 2/3 of the way along
    for j in (1, 2, 4):
        low, t = 3 * (j // 3), (j % 3) / 3
        for line in (rough[3], rough[:, 3]):  # a row and a column through lattice points
            assert line[j] == pytest.approx((1 - t) * line[low] + t * line[low + 3]), j
    corners = rough[0, 0], rough[0, 3], rough[3, 0], rough[3, 3]
    assert rough[1, 1] == pytest.approx(np.dot([4, 2, 2, 1], corners) / 9)  # bilinear at (1/3, 1/3)
    assert -amplitude <= rough.min() < -0.8 * amplitude and 0.8 * amplitude < rough.max() <= amplitude
    # at the default 0.1 m spacing and resolution, every sample is a draw of its own
    fine = tiles.random_rough(N, RES, np.random.default_rng(3), amplitude=amplitude)
    off_midpoint = np.abs(fine[:, 1:-1] - (fine[:, :-2] + fine[:, 2:]) / 2)  # [rows, interior columns]
    assert off_midpoint.max(axis=0).min() > 1e-3  # no column is the midpoint of its neighbours


def test_obstacle_boxes_have_faces_of_half_a_metre_to_two_and_lie_anywhere_on_the_tile(monkeypatch):
    monkeypatch.setattr(tiles, "OBSTACLES", 1)  # one box per tile, so that each is measured whole,
    monkeypatch.setattr(tiles, "PLATFORM", 0.0)  # and none is cut by the platform
    faces, first, last = [], [], []  # per box: along y (rows), along x (columns)
    for seed in range(300):
        heights = tiles.obstacles(N, RES, np.random.default_rng(seed), height=0.2)
        rows, cols = np.nonzero(heights)
        sunk = int(heights[rows[0], cols[0]] < 0)
        # a raised box covers its face's end samples, a sunk one only the samples between (see box)
        faces.append(((rows.max() - rows.min() + 2 * sunk) * RES, (cols.max() - cols.min() + 2 * sunk) * RES))
        first.append((rows.min() - sunk, cols.min() - sunk))
        last.append((rows.max() + sunk, cols.max() + sunk))
    np.testing.assert_allclose([np.min(faces, axis=0), np.max(faces, axis=0)], [[0.5, 0.5], [2.0, 2.0]])
    assert np.min(first, axis=0).tolist() == [0, 0] and np.max(last, axis=0).tolist() == [N - 1, N - 1]


def test_wave_is_a_sum_of_sines():
    wave = tiles.wave(N, RES, RNG, amplitude=0.05)
    x = 0.55  # sample 5's centre
    expected = 0.05 * 0.5 * (np.sin(2 * np.pi * x / 2.0) + np.sin(2 * np.pi * 0.05 / 2.0))
    assert wave[0, 5] == pytest.approx(expected)
