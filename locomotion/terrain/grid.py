"""The terrain grid: tiles of every type and difficulty laid out in one heightfield, with a border."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from locomotion.checked_dataclasses import check_params
from locomotion.config import TerrainConfig
from locomotion.errors import UserInputError, unknown_name
from locomotion.terrain.tiles import TILE_TYPES, tile_params

SPAWN_RADIUS = 0.5  # m: a robot spawns above the highest ground within this distance of a tile centre


@dataclass(frozen=True)
class Terrain:
    """Heights [rows, cols] in m; sample [i, j] lies at (x, y) = origin + (j, i) · resolution.

    Tile (level, col) covers x ∈ [col, col + 1) · tile_size and y ∈ [level, level + 1) · tile_size.
    """

    heights: np.ndarray
    resolution: float
    origin: tuple[float, float]  # world (x, y) of sample [0, 0]
    tile_size: float
    num_levels: int
    column_types: tuple[str, ...]  # the tile type of each column

    @property
    def num_cols(self) -> int:
        return len(self.column_types)

    def tile_center(self, level: int, col: int) -> tuple[float, float]:
        return ((col + 0.5) * self.tile_size, (level + 0.5) * self.tile_size)

    def height_at(self, x: float, y: float) -> float:
        """Height at the sample nearest (x, y) (host side; the env samples bilinearly on the device)."""
        i = round((y - self.origin[1]) / self.resolution)
        j = round((x - self.origin[0]) / self.resolution)
        return float(
            self.heights[np.clip(i, 0, self.heights.shape[0] - 1), np.clip(j, 0, self.heights.shape[1] - 1)]
        )

    def spawn_origins(self) -> np.ndarray:
        """[levels, cols, 3]: tile centres, at the highest ground within SPAWN_RADIUS of each."""
        origins = np.zeros((self.num_levels, self.num_cols, 3))
        r = round(SPAWN_RADIUS / self.resolution)
        for level in range(self.num_levels):
            for col in range(self.num_cols):
                x, y = self.tile_center(level, col)
                i = round((y - self.origin[1]) / self.resolution)
                j = round((x - self.origin[0]) / self.resolution)
                patch = self.heights[i - r : i + r + 1, j - r : j + r + 1]
                origins[level, col] = (x, y, patch.max())
        return origins


def column_types(cfg: TerrainConfig) -> tuple[str, ...]:
    """Share the columns among the types in proportion, in the order the config lists them."""
    for name in cfg.proportions:
        if name not in TILE_TYPES:
            raise unknown_name("terrain type", name, TILE_TYPES)
    total = sum(cfg.proportions.values())
    if total <= 0 or any(share < 0 for share in cfg.proportions.values()):
        raise UserInputError(
            f"terrain.proportions must be non-negative with a positive sum, got {cfg.proportions}"
        )
    bounds = np.cumsum([share / total for share in cfg.proportions.values()])
    names = list(cfg.proportions)
    return tuple(names[int(np.searchsorted(bounds, (c + 0.5) / cfg.num_cols))] for c in range(cfg.num_cols))


def level_params(cfg: TerrainConfig, name: str, difficulty: float, where: str = "") -> dict[str, float]:
    """Tile type `name`'s checked parameters at `difficulty`, with the task's level ranges; errors
    name a parameter `<where>.<param>`, by default as the task sets it (terrain.level_ranges.<name>)."""
    if name not in TILE_TYPES:
        raise unknown_name("terrain type", name, TILE_TYPES)
    ranges = cfg.level_ranges.get(name, {})
    where = where or f"terrain.level_ranges.{name}"
    return check_params(TILE_TYPES[name].make, tile_params(name, difficulty, ranges), where)


def generate(cfg: TerrainConfig) -> Terrain:
    """The grid for `cfg`, the same for the same seed."""
    if cfg.num_levels < 1 or cfg.num_cols < 1:
        raise UserInputError(
            f"terrain needs at least one level and column, got {cfg.num_levels}, {cfg.num_cols}"
        )
    for name in cfg.level_ranges:
        level_params(cfg, name, 0.0)  # a type the grid may not use is checked too
    n = round(cfg.tile_size / cfg.resolution)
    b = round(cfg.border / cfg.resolution)
    types = column_types(cfg)
    rng = np.random.default_rng(cfg.seed)
    heights = np.zeros((cfg.num_levels * n + 2 * b, len(types) * n + 2 * b))
    for level in range(cfg.num_levels):
        difficulty = level / max(cfg.num_levels - 1, 1)
        for col, name in enumerate(types):
            params = level_params(cfg, name, difficulty)
            tile = TILE_TYPES[name].make(n, cfg.resolution, rng, **params)
            heights[b + level * n : b + (level + 1) * n, b + col * n : b + (col + 1) * n] = tile
    origin = (-b * cfg.resolution + 0.5 * cfg.resolution, -b * cfg.resolution + 0.5 * cfg.resolution)
    return Terrain(heights.astype(np.float32), cfg.resolution, origin, cfg.tile_size, cfg.num_levels, types)
