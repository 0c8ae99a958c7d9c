"""Tile types: each fills one square tile's heights (m) from its parameters, and a level table maps a
difficulty d in [0, 1] to the parameters that grow harder.

A tile function is `(n, resolution, rng, *, params) -> heights [n, n]`, registered by name with its
level table: `{parameter: (easiest, hardest)}`, linear in d; parameters outside the table keep the
function's defaults. Index [i, j] is the sample at local (x, y) = (j + 0.5, i + 0.5) · resolution.
Types with a platform keep a flat square of side PLATFORM at the centre, where robots spawn.

Sizes hold at the surface a foot meets. MuJoCo's heightfield is linear between samples, so a wall
slopes over one sample: a raised face (a stone's top, a raised box's top) spans its samples'
outermost centres, a sunk face's opening (a gap, a pit) the raised samples on either side of it.
Sizes are whole samples: they are rounded to the resolution.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Annotated, Any

import numpy as np

from locomotion.errors import UserInputError
from locomotion.ranges import NON_NEGATIVE, POSITIVE, Range

PLATFORM = 2.0  # m, side of the flat spawn square at a tile's centre
PIT_DEPTH = 1.0  # m below the stones
OBSTACLES = 40  # boxes per obstacles tile
OBSTACLE_SIDES = (0.5, 2.0)  # m, the range of a box's sides

TileFn = Callable[..., np.ndarray]


@dataclass(frozen=True)
class TileType:
    make: TileFn
    levels: dict[str, tuple[float, float]]  # parameter -> (easiest, hardest), linear in difficulty


TILE_TYPES: dict[str, TileType] = {}


def register(**levels: tuple[float, float]) -> Callable[[TileFn], TileFn]:
    def add(fn: TileFn) -> TileFn:
        TILE_TYPES[fn.__name__] = TileType(fn, levels)
        return fn

    return add


def samples(length: float, resolution: float) -> int:
    """A length in whole samples."""
    return round(length / resolution)


def edge_distance(n: int, resolution: float) -> np.ndarray:
    """[n, n] distance (m) from each sample to the tile's edge, along the nearer axis: 0 at the rim,
    half the tile at the centre. Level sets are squares, as for a pyramid."""
    half = n * resolution / 2
    u = (np.arange(n) + 0.5) * resolution - half  # sample centres about the tile centre
    return half - np.maximum(np.abs(u)[None, :], np.abs(u)[:, None])


def _ramp(n: int, resolution: float) -> np.ndarray:
    """Distance climbed from the rim toward the platform: min(edge distance, rim-to-platform)."""
    return np.minimum(edge_distance(n, resolution), n * resolution / 2 - PLATFORM / 2)


def _platform(n: int, resolution: float) -> np.ndarray:
    return edge_distance(n, resolution) >= n * resolution / 2 - PLATFORM / 2


@register()
def flat(n, resolution, rng):
    return np.zeros((n, n))


@register(amplitude=(0.02, 0.10))
def random_rough(
    n,
    resolution,
    rng,
    *,
    amplitude: Annotated[float, NON_NEGATIVE],
    spacing: Annotated[float, POSITIVE] = 0.1,
):
    """Heights uniform in ±amplitude on a lattice every `spacing` m, linear in between (one sample
    per lattice point when the resolution is the spacing)."""
    k = max(samples(spacing, resolution), 1)
    lattice = rng.uniform(-amplitude, amplitude, (n // k + 2, n // k + 2))
    at = np.arange(n) / k  # every sample's position in lattice steps
    x0, t = at.astype(int), at % 1
    rows = lattice[:, x0] * (1 - t) + lattice[:, x0 + 1] * t  # along x: [lattice rows, n]
    return rows[x0] * (1 - t)[:, None] + rows[x0 + 1] * t[:, None]


@register(degrees=(0.0, 22.0))
def slope_up(n, resolution, rng, *, degrees: Annotated[float, Range(ge=0, lt=90)]):
    """A pyramid rising at `degrees` from the rim to the central platform."""
    return math.tan(math.radians(degrees)) * _ramp(n, resolution)


@register(degrees=(0.0, 22.0))
def slope_down(n, resolution, rng, *, degrees: Annotated[float, Range(ge=0, lt=90)]):
    """An inverted pyramid: the platform at the bottom."""
    return -slope_up(n, resolution, rng, degrees=degrees)


@register(step_height=(0.05, 0.23))
def stairs_up(
    n,
    resolution,
    rng,
    *,
    step_height: Annotated[float, NON_NEGATIVE],
    step_width: Annotated[float, POSITIVE] = 0.3,
):
    """Square rings of tread `step_width`, each `step_height` above the one outside it. A riser
    slopes over the one sample astride its edge, so a tread's flat part is step_width − resolution."""
    return step_height * np.floor(_ramp(n, resolution) / step_width + 1e-9)


@register(step_height=(0.05, 0.23))
def stairs_down(
    n,
    resolution,
    rng,
    *,
    step_height: Annotated[float, NON_NEGATIVE],
    step_width: Annotated[float, POSITIVE] = 0.3,
):
    return -stairs_up(n, resolution, rng, step_height=step_height, step_width=step_width)


def box(heights: np.ndarray, row: int, col: int, rows: int, cols: int, z: float) -> None:
    """Raise (z > 0) or sink (z < 0) a box whose face at the surface spans `rows` × `cols` sample
    steps from sample [row, col]: a raised box covers those steps' end samples too, a sunk box only
    the samples strictly inside them, so that its opening is the face."""
    inset = 1 if z < 0 else 0
    heights[row + inset : row + rows + 1 - inset, col + inset : col + cols + 1 - inset] = z


@register(height=(0.05, 0.20))
def obstacles(n, resolution, rng, *, height: Annotated[float, Range(ge=0.05)]):
    """OBSTACLES boxes with sides of OBSTACLE_SIDES m at the surface, each raised or sunk by 0.05 m
    to `height`, overlapping where they fall; the platform stays clear."""
    heights = np.zeros((n, n))
    low, high = (samples(side, resolution) for side in OBSTACLE_SIDES)
    for _ in range(OBSTACLES):
        rows, cols = rng.integers(low, high + 1, size=2)
        row, col = rng.integers(0, n - rows), rng.integers(0, n - cols)
        box(heights, row, col, rows, cols, rng.choice([-1.0, 1.0]) * rng.uniform(0.05, height))
    heights[_platform(n, resolution)] = 0.0
    return heights


@register(stone=(1.5, 0.5), gap=(0.1, 0.5))
def stepping_stones(
    n,
    resolution,
    rng,
    *,
    stone: Annotated[float, POSITIVE],
    gap: Annotated[float, POSITIVE],
):
    """Square stones of side `stone` (the flat top), `gap` apart at the surface, over pits
    PIT_DEPTH deep; from the rim, every stone + gap. A gap needs a pit sample between two stone
    edges, so at least 2 samples."""
    top, between = samples(stone, resolution), samples(gap, resolution)
    if between < 2:
        raise UserInputError(
            f"stepping_stones gap {gap} m is less than 2 samples of the heightfield's {resolution} m "
            "(set a finer terrain.resolution)"
        )
    on_stone = np.arange(n) % (top + between) <= top  # a stone's top spans `top` sample steps
    heights = np.where(on_stone[None, :] & on_stone[:, None], 0.0, -PIT_DEPTH)
    heights[_platform(n, resolution)] = 0.0
    return heights


@register(amplitude=(0.05, 0.20))
def wave(
    n,
    resolution,
    rng,
    *,
    amplitude: Annotated[float, NON_NEGATIVE],
    wavelength: Annotated[float, POSITIVE] = 2.0,
):
    """h = A (sin(2πx/λ) + sin(2πy/λ)) / 2."""
    x = (np.arange(n) + 0.5) * resolution
    k = 2 * np.pi / wavelength
    return amplitude * 0.5 * (np.sin(k * x)[None, :] + np.sin(k * x)[:, None])


def tile_params(
    name: str, difficulty: float, overrides: dict[str, tuple[float, float]] | None = None
) -> dict[str, Any]:
    """The parameters of tile type `name` at `difficulty`: its level table, with `overrides`
    (parameter -> (easiest, hardest)) in place of its entries."""
    table = TILE_TYPES[name].levels | (overrides or {})
    return {key: low + (high - low) * difficulty for key, (low, high) in table.items()}
