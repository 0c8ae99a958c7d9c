"""Tile types: each fills one square tile's heights (m) for a difficulty d in [0, 1].

A tile function is `(n, resolution, difficulty, rng) -> heights [n, n]`, registered by name. Index
[i, j] is the sample at local (x, y) = (j, i) · resolution. Types with a platform keep a flat square
of side PLATFORM at the centre, where robots spawn.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

PLATFORM = 2.0  # m, side of the flat spawn square at a tile's centre
STEP_WIDTH = 0.3  # m, tread of the pyramid stairs

TileFn = Callable[[int, float, float, np.random.Generator], np.ndarray]
TILE_TYPES: dict[str, TileFn] = {}


def register(fn: TileFn) -> TileFn:
    TILE_TYPES[fn.__name__] = fn
    return fn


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


@register
def flat(n, resolution, difficulty, rng):
    return np.zeros((n, n))


@register
def random_rough(n, resolution, difficulty, rng):
    """Uniform noise of amplitude 0.02 m (easiest) to 0.10 m (hardest) at every sample."""
    amplitude = 0.02 + 0.08 * difficulty
    return rng.uniform(-amplitude, amplitude, (n, n))


def slope(difficulty: float) -> float:
    """Gradient (rise/run) of the pyramid slopes: 0 to 0.4 (22°)."""
    return 0.4 * difficulty


@register
def slope_up(n, resolution, difficulty, rng):
    """A pyramid rising at `slope(d)` from the rim to the central platform."""
    return slope(difficulty) * _ramp(n, resolution)


@register
def slope_down(n, resolution, difficulty, rng):
    """An inverted pyramid: the platform at the bottom."""
    return -slope_up(n, resolution, difficulty, rng)


def step_height(difficulty: float) -> float:
    """Riser of the pyramid stairs: 0.05 m to 0.23 m."""
    return 0.05 + 0.18 * difficulty


@register
def stairs_up(n, resolution, difficulty, rng):
    """Square rings of tread STEP_WIDTH, each `step_height(d)` above the one outside it."""
    return step_height(difficulty) * np.floor(_ramp(n, resolution) / STEP_WIDTH + 1e-9)


@register
def stairs_down(n, resolution, difficulty, rng):
    return -stairs_up(n, resolution, difficulty, rng)


@register
def obstacles(n, resolution, difficulty, rng):
    """40 boxes of 0.5–2 m sides, each raised or sunk by up to 0.05–0.20 m; the platform stays clear."""
    heights = np.zeros((n, n))
    max_height = 0.05 + 0.15 * difficulty
    for _ in range(40):
        w, h = rng.integers(round(0.5 / resolution), round(2.0 / resolution) + 1, size=2)
        i, j = rng.integers(0, n - h), rng.integers(0, n - w)
        heights[i : i + h, j : j + w] = rng.choice([-1.0, 1.0]) * rng.uniform(0.05, max_height)
    heights[_platform(n, resolution)] = 0.0
    return heights


@register
def stepping_stones(n, resolution, difficulty, rng):
    """Square stones (1.5 m down to 0.5 m) separated by gaps (0.05 m up to 0.5 m) over 1 m deep pits.

    The heightfield's triangles slope a pit's walls over one sample, so a gap of k samples opens
    (k + 1) · resolution wide at the surface.
    """
    stone = 1.5 - 1.0 * difficulty
    gap = 0.05 + 0.45 * difficulty
    position = (np.arange(n) + 0.5) * resolution
    on_stone = np.remainder(position, stone + gap) < stone
    heights = np.where(on_stone[None, :] & on_stone[:, None], 0.0, -1.0)
    heights[_platform(n, resolution)] = 0.0
    return heights


@register
def wave(n, resolution, difficulty, rng):
    """h = A (sin(2πx/λ) + sin(2πy/λ)) / 2 with λ = 2 m and A from 0.05 m to 0.20 m."""
    amplitude, wavelength = 0.05 + 0.15 * difficulty, 2.0
    x = (np.arange(n) + 0.5) * resolution
    k = 2 * np.pi / wavelength
    return amplitude * 0.5 * (np.sin(k * x)[None, :] + np.sin(k * x)[:, None])
