"""The terrain matrix over training: `locomotion eval --terrain-matrix` at a run's checkpoints.

    python tools/matrix_curve.py RUN_DIR [--every K] [--envs-per-cell N] [--device cuda]

For every K-th checkpoint (and the last), the task's terrain matrix (eval's protocol: every tile type
× level, a fixed command, no randomization) gives one row: the iteration, the training minutes, the
curriculum's mean level and share of robots on the top two levels as logged at that iteration, the
matrix's mean success and each tile type's mean success over its levels. The rows are printed as
they come and written to RUN_DIR/matrix_curve.csv.
"""

from __future__ import annotations

import argparse
import csv
import math
import statistics
import sys
from typing import Any

from locomotion.cli.common import positive
from locomotion.config import check_terrain_grid, read_config
from locomotion.errors import UserInputError
from locomotion.evaluate import terrain_matrix
from locomotion.time_to_bar import every_kth, minutes_by_iteration, run_dir_arg
from locomotion.train.checkpoint import checkpoints, iteration_of
from locomotion.train.logger import read_metrics

LOGGED = {"mean_level": "Curriculum/mean_level", "top_two_share": "Curriculum/top_two_share"}


def curve_row(iteration: int, minutes: float, logged: dict[str, float], matrix: list[dict]) -> dict[str, Any]:
    """One row of the curve from a checkpoint's terrain matrix (rows of type, level, success_rate)."""
    types = dict.fromkeys(cell["type"] for cell in matrix)
    by_type = {t: statistics.mean(c["success_rate"] for c in matrix if c["type"] == t) for t in types}
    return {
        "iteration": iteration,
        "minutes": round(minutes, 2),
        **{name: round(value, 3) for name, value in logged.items()},
        "mean_success": round(statistics.mean(c["success_rate"] for c in matrix), 3),
        **{f"success_{t}": round(value, 3) for t, value in by_type.items()},
    }


def main() -> None:
    formatter = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=formatter)
    parser.add_argument("run_dir", type=run_dir_arg)
    parser.add_argument(
        "--every", type=positive, default=1, help="evaluate every K-th checkpoint (and the last)"
    )
    parser.add_argument("--envs-per-cell", type=positive, help="robots per cell (default: the task's)")
    parser.add_argument("--device", default=None)
    args = parser.parse_args()
    task = read_config(args.run_dir / "config.json")
    try:
        check_terrain_grid(task)
    except UserInputError as error:
        sys.exit(f"{args.run_dir}: {error}")
    found = sorted((iteration_of(p), p) for p in checkpoints(args.run_dir))
    if not found:
        sys.exit(f"{args.run_dir} holds no checkpoint")
    minutes = minutes_by_iteration(args.run_dir)
    metrics = read_metrics(args.run_dir)
    logged = {name: {it: value for it, _, value in metrics.get(tag, [])} for name, tag in LOGGED.items()}
    rows = []
    for index in every_kth(len(found), args.every):
        iteration, path = found[index]
        matrix = terrain_matrix(task, path, args.envs_per_cell, args.device)
        at_iteration = {name: series.get(iteration, math.nan) for name, series in logged.items()}
        rows.append(curve_row(iteration, minutes.get(iteration, math.nan), at_iteration, matrix))
        print(", ".join(f"{k} {v}" for k, v in rows[-1].items()), flush=True)
    out = args.run_dir / "matrix_curve.csv"
    with open(out, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
