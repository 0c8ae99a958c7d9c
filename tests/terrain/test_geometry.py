"""Every tile type's nominal sizes, measured on a generated grid at the rough tasks' 0.05 m resolution.

Sizes are read off the heights as a foot meets them, MuJoCo's heightfield being linear between
samples: a riser is a change of height between neighbouring samples; a flat face spans the centres of
its first and last samples; a gap at the surface runs from the last sample of one stone to the first of
the next. Expected values are the level tables' (tiles.py) at d = level / 9, worked out by hand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from locomotion.config import TerrainConfig
from locomotion.terrain.grid import Terrain, generate
from locomotion.terrain.tiles import TILE_TYPES

RES = 0.05
N = 160  # samples per 8 m tile
LEVELS = (0, 4, 9)  # of 10: d = 0, 4/9, 1


@pytest.fixture(scope="module")
def terrain() -> Terrain:
    types = {name: 1.0 for name in TILE_TYPES}
    return generate(TerrainConfig(kind="grid", num_levels=10, num_cols=len(types), proportions=types))


def tile(terrain: Terrain, name: str, level: int) -> np.ndarray:
    """[N, N] heights of the tile of type `name` on `level`."""
    border = round(-terrain.origin[0] / RES + 0.5)  # samples before tile (0, 0)
    row, col = border + level * N, border + terrain.column_types.index(name) * N
    return terrain.heights[row : row + N, col : col + N].astype(np.float64)


def runs(line: np.ndarray) -> list[tuple[float, int]]:
    """(height, samples) of each run of equal heights along `line`, the last (cut by the tile's
    edge) left out."""
    edges = np.flatnonzero(np.diff(line) != 0) + 1
    starts = np.concatenate([[0], edges])
    lengths = np.diff(np.concatenate([starts, [len(line)]]))
    return [(float(line[s]), int(k)) for s, k in zip(starts, lengths, strict=True)][:-1]


@pytest.mark.parametrize(("level", "riser"), [(0, 0.05), (4, 0.13), (9, 0.23)])
@pytest.mark.parametrize(("name", "sign"), [("stairs_up", 1), ("stairs_down", -1)])
def test_stairs_have_their_riser_height_and_tread(terrain, name, sign, level, riser):
    rim_to_platform = tile(terrain, name, level)[N // 2, : N // 2]  # the middle row, rim to centre
    steps = np.flatnonzero(np.diff(rim_to_platform))
    np.testing.assert_allclose(np.diff(rim_to_platform)[steps], sign * riser, atol=1e-6)
    edges = (steps + 1) * RES  # a riser lies between two samples, on the sample boundary
    np.testing.assert_allclose(
        edges, 0.3 * np.arange(1, 11), atol=1e-9
    )  # 0.3 m treads, 10 up to the platform
    flats = [k for _, k in runs(rim_to_platform)[1:]]  # each tread between two risers
    assert set(flats) == {6}  # the flat part: 5 steps of 0.05 m = 0.25 m, the riser takes the rest


@pytest.mark.parametrize(("level", "degrees"), [(0, 0.0), (4, 88 / 9), (9, 22.0)])
@pytest.mark.parametrize(("name", "sign"), [("slope_up", 1), ("slope_down", -1)])
def test_slopes_have_their_angle(terrain, name, sign, level, degrees):
    ramp = tile(terrain, name, level)[N // 2, : 3 * 20]  # the first 3 m in from the rim
    angles = np.degrees(np.arctan(sign * np.diff(ramp) / RES))
    np.testing.assert_allclose(angles, degrees, atol=1e-3)  # heights are float32


@pytest.mark.parametrize(
    ("level", "stone", "gap"),
    # stone 1.5 − d, gap 0.1 + 0.4 d, in whole samples: at d = 4/9, 1.056 → 1.05 m and 0.278 → 0.30 m
    [(0, 1.5, 0.1), (4, 1.05, 0.3), (9, 0.5, 0.5)],
)
def test_stepping_stones_have_their_size_and_gap_at_the_surface(terrain, level, stone, gap):
    heights = tile(terrain, "stepping_stones", level)
    for line in (heights[0], heights[:, 0]):  # a row and a column of stones from the rim
        pattern = runs(line)
        stones = [(k - 1) * RES for h, k in pattern if h == 0.0]  # first to last centre of a top
        gaps = [(k + 1) * RES for h, k in pattern if h == -1.0]  # last stone sample to the next's first
        np.testing.assert_allclose(stones, stone, atol=1e-9)
        np.testing.assert_allclose(gaps, gap, atol=1e-9)
        assert len(gaps) >= 3


@pytest.mark.parametrize(("level", "height"), [(0, 0.05), (4, 0.05 + 0.6 / 9), (9, 0.20)])
def test_obstacles_rise_and_sink_within_their_height(terrain, level, height):
    heights = tile(terrain, "obstacles", level)
    boxes = np.abs(heights[heights != 0])
    assert boxes.min() >= 0.05 - 1e-6 and boxes.max() <= height + 1e-6
    assert boxes.max() > 0.9 * height  # 40 boxes, uniform in [0.05, height]
    assert (heights > 0).any() and (heights < 0).any()


@pytest.mark.parametrize(("level", "amplitude"), [(0, 0.02), (4, 0.02 + 0.32 / 9), (9, 0.10)])
def test_random_rough_has_its_amplitude_on_a_10_cm_lattice(terrain, level, amplitude):
    heights = tile(terrain, "random_rough", level)
    assert np.abs(heights).max() <= amplitude + 1e-6 and np.abs(heights).max() > 0.9 * amplitude
    # every other sample lies halfway between its neighbours: the lattice is 2 samples = 0.1 m
    np.testing.assert_allclose(heights[:, 1:-1:2], (heights[:, :-2:2] + heights[:, 2::2]) / 2, atol=1e-6)
    np.testing.assert_allclose(heights[1:-1:2], (heights[:-2:2] + heights[2::2]) / 2, atol=1e-6)
    # and no coarser: the lattice points between them bend the surface
    bend = np.abs(heights[:, 2:-1:2] - (heights[:, 1:-2:2] + heights[:, 3::2]) / 2)
    assert bend.max(axis=0).min() > 1e-4


@pytest.mark.parametrize(("level", "amplitude"), [(0, 0.05), (4, 0.05 + 0.6 / 9), (9, 0.20)])
def test_waves_have_their_amplitude_and_wavelength(terrain, level, amplitude):
    row = tile(terrain, "wave", level)[N // 4 - 1]  # y = 1.975 m: sin(2πy/2) ≈ 0, so h ≈ A sin(πx) / 2
    peaks = np.flatnonzero((row[1:-1] > row[:-2]) & (row[1:-1] >= row[2:])) + 1
    np.testing.assert_allclose(np.diff(peaks) * RES, 2.0, atol=RES)  # the wavelength
    half = amplitude / 2 * math.sin(2 * math.pi * (N // 4 - 0.5) * RES / 2)
    assert row.max() == pytest.approx(amplitude / 2 * math.sin(math.pi * 0.525) + half, abs=1e-6)


def test_flat_is_flat(terrain):
    assert not tile(terrain, "flat", 9).any()
