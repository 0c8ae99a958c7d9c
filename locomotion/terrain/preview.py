"""A picture of the terrain grid: the height map, the tile grid, and each column's type and level."""

from __future__ import annotations

from pathlib import Path

from locomotion.figures import pyplot
from locomotion.terrain.grid import Terrain


def save_preview(terrain: Terrain, path: Path, title: str) -> None:
    """Write a PNG of the height map with tile boundaries, type labels (columns) and levels (rows)."""
    plt = pyplot()
    rows, cols = terrain.heights.shape
    x0, y0 = terrain.origin
    extent = (x0, x0 + cols * terrain.resolution, y0, y0 + rows * terrain.resolution)
    width = terrain.num_cols * terrain.tile_size
    height = terrain.num_levels * terrain.tile_size
    fig, ax = plt.subplots(
        figsize=(min(16, 2 + 0.6 * terrain.num_cols), min(12, 2 + 0.6 * terrain.num_levels))
    )
    image = ax.imshow(terrain.heights, origin="lower", extent=extent, cmap="terrain")
    fig.colorbar(image, ax=ax, label="height (m)", shrink=0.8)
    for k in range(terrain.num_cols + 1):
        ax.axvline(k * terrain.tile_size, color="k", lw=0.5)
    for k in range(terrain.num_levels + 1):
        ax.axhline(k * terrain.tile_size, color="k", lw=0.5)
    ax.set_xticks([(c + 0.5) * terrain.tile_size for c in range(terrain.num_cols)])
    ax.set_xticklabels(terrain.column_types, rotation=60, ha="right", fontsize=8)
    ax.set_yticks([(level + 0.5) * terrain.tile_size for level in range(terrain.num_levels)])
    ax.set_yticklabels([f"level {level}" for level in range(terrain.num_levels)], fontsize=8)
    ax.set_xlim(extent[0], max(extent[1], width))
    ax.set_ylim(extent[2], max(extent[3], height))
    ax.set_title(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
