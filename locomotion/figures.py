"""Figures saved to files for eval and ablation reports (matplotlib, drawn off-screen): terrain-matrix
heatmaps and learning curves."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def success_grid(rows: Sequence[dict]) -> tuple[list[str], list[int], np.ndarray]:
    """Terrain-matrix rows -> (types, levels, success [types, levels])."""
    types = list(dict.fromkeys(r["type"] for r in rows))
    levels = sorted({r["level"] for r in rows})
    grid = np.full((len(types), len(levels)), np.nan)
    for r in rows:
        grid[types.index(r["type"]), levels.index(r["level"])] = r["success_rate"]
    return types, levels, grid


def save_heatmaps(matrices: Mapping[str, Sequence[dict]], path: Path) -> None:
    """Success rate by type × level, one panel per entry of `matrices` (title -> matrix rows)."""
    plt = pyplot()
    grids = [success_grid(rows) for rows in matrices.values()]
    panel_width = 1.5 + 0.5 * max(len(levels) for _, levels, _ in grids)  # room for "0.00" per cell
    # shared y: only the first panel names the types, so the labels do not run into the panel beside
    fig, axes = plt.subplots(
        1, len(matrices), figsize=(panel_width * len(matrices) + 1, 4), squeeze=False, sharey=True
    )
    image = None
    for ax, title, (types, levels, grid) in zip(axes[0], matrices, grids, strict=True):
        image = ax.imshow(grid, vmin=0, vmax=1, cmap="RdYlGn", aspect="auto")
        ax.set_xticks(range(len(levels)), [str(level) for level in levels])
        ax.set_yticks(range(len(types)), types)
        ax.set_xlabel("difficulty level")
        ax.set_title(title, fontsize=10)
        for (i, j), value in np.ndenumerate(grid):
            ax.text(j, i, f"{value:.2f}", ha="center", va="center", fontsize=7)
    fig.colorbar(image, ax=axes[0].tolist(), label="success rate", shrink=0.9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80, bbox_inches="tight")
    plt.close(fig)


def save_curves(
    series: Mapping[str, tuple[np.ndarray, np.ndarray, np.ndarray]], path: Path, ylabel: str
) -> None:
    """Mean ± std curves: label -> (x, mean, std)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for label, (x, mean, std) in series.items():
        ax.plot(x, mean, label=label)
        ax.fill_between(x, mean - std, mean + std, alpha=0.25)
    ax.set_xlabel("iteration")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80, bbox_inches="tight")
    plt.close(fig)
