"""The terrain curriculum: which tile each env's robot starts on, and how its level moves."""

from __future__ import annotations

import torch

from locomotion.config import TerrainConfig
from locomotion.terrain.grid import Terrain


def next_levels(
    level: torch.Tensor,
    distance: torch.Tensor,
    commanded: torch.Tensor,
    tile_size: float,
    num_levels: int,
    random_level: torch.Tensor,
    restart: torch.Tensor,
) -> torch.Tensor:
    """Levels [N] after an episode in which each robot walked `distance` [N] of `commanded` [N] m.

    Up a level past half a tile; down a level below half the commanded distance (never below 0);
    robots that climb past the top level go to `random_level` [N] where `restart` [N] holds, and
    stay on the top level where it does not.
    """
    up = distance > tile_size / 2
    down = (distance < 0.5 * commanded) & ~up
    level = (level + up.long() - down.long()).clamp(min=0)
    solved = level >= num_levels
    return torch.where(solved & restart, random_level, level.clamp(max=num_levels - 1))


class TerrainCurriculum:
    """Each env's tile (level = row, column = type). Column i mod num_cols is fixed per env.

    `level` and `column` are written in place, so a captured step keeps reading the live values.
    """

    def __init__(
        self, terrain: Terrain, cfg: TerrainConfig, num_envs: int, device: str, generator: torch.Generator
    ):
        self.cfg = cfg
        self.num_levels = terrain.num_levels
        self.tile_size = terrain.tile_size
        self._generator = generator
        self._table = torch.as_tensor(
            terrain.spawn_origins(), dtype=torch.float32, device=device
        )  # [L, C, 3]
        self.column = torch.arange(num_envs, device=device) % terrain.num_cols
        top = min(cfg.max_init_level, self.num_levels - 1) if cfg.curriculum else self.num_levels - 1
        self.level = self._random_levels(num_envs, top + 1)
        self.pinned = False

    def _random_levels(self, n: int, high: int) -> torch.Tensor:
        return torch.randint(0, high, (n,), device=self.column.device, generator=self._generator)

    def origins(self) -> torch.Tensor:
        """[N, 3] spawn points of every env's tile."""
        return self._table[self.level, self.column]

    def update(self, mask: torch.Tensor, distance: torch.Tensor, commanded: torch.Tensor) -> None:
        """Move the levels of the envs in `mask`, whose episodes just ended."""
        if self.pinned:
            return
        random_level = self._random_levels(len(mask), self.num_levels)
        if self.cfg.curriculum:
            draw = torch.rand(len(mask), device=mask.device, generator=self._generator)
            restart = draw < self.cfg.top_level_restart
            new = next_levels(
                self.level, distance, commanded, self.tile_size, self.num_levels, random_level, restart
            )
        else:
            new = random_level  # spread uniformly over the levels
        self.level.copy_(torch.where(mask, new, self.level))

    def restore(self, levels: torch.Tensor) -> None:
        """Continue from saved levels. With another number of envs, each env draws one of the saved
        levels, so the distribution over levels carries over."""
        levels = levels.to(self.level.device)
        if len(levels) != len(self.level):
            levels = levels[self._random_levels(len(self.level), len(levels))]
        self.level.copy_(levels)

    def pin(self, level: torch.Tensor, column: torch.Tensor) -> None:
        """Fix every env's tile (for evaluation); levels no longer move."""
        self.level.copy_(level)
        self.column.copy_(column)
        self.pinned = True

    def log(self) -> dict[str, torch.Tensor]:
        """Mean level, the share of envs on the top two levels and on each level."""
        levels = torch.arange(self.num_levels, device=self.level.device)
        shares = (self.level[:, None] == levels).float().mean(dim=0)  # [L]; bincount would sync
        return {
            "Curriculum/mean_level": self.level.float().mean(),
            "Curriculum/top_two_share": shares[-2:].sum(),
        } | {f"Curriculum/level_{k}": share for k, share in enumerate(shares)}
