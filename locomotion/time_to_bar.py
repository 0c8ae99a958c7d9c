"""Time to a bar: evaluate a run's checkpoints (`locomotion eval`'s protocol) to find the first whose
tracking errors and fall rate meet a bar, and summarize that over seeds.

`tools/eval_curve.py` (one run) and `tools/race_to_bar.py` (several algorithms and seeds) are its
command lines; `add_bar_options`, `bar_from` and `run_dir_arg` are their shared options.
"""

from __future__ import annotations

import argparse
import csv
import math
import statistics
from collections.abc import Callable
from pathlib import Path
from typing import Any

from locomotion.bar import Bar
from locomotion.config import read_config
from locomotion.deploy import number_cell
from locomotion.errors import UserInputError
from locomotion.evaluate import eval_env, evaluate
from locomotion.train.checkpoint import checkpoints as run_checkpoints
from locomotion.train.checkpoint import iteration_of
from locomotion.train.logger import read_metrics


def add_bar_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bar-lin", type=float, default=0.15, help="m/s")
    parser.add_argument("--bar-yaw", type=float, default=0.2, help="rad/s")
    parser.add_argument("--bar-falls", type=float, default=0.02, help="fraction")


def bar_from(args: argparse.Namespace) -> Bar:
    return Bar(args.bar_lin, args.bar_yaw, args.bar_falls)


def run_dir_arg(text: str) -> Path:
    """An argparse type: a training run's directory (it holds config.json and metrics.csv)."""
    path = Path(text)
    missing = [name for name in ("config.json", "metrics.csv") if not (path / name).is_file()]
    if missing:
        raise argparse.ArgumentTypeError(f"{path} is not a run directory (no {', '.join(missing)})")
    return path


def minutes_by_iteration(run_dir: Path) -> dict[int, float]:
    # Perf/steps_per_s: every algorithm logs it, every iteration
    return {it: wall / 60 for it, wall, _ in read_metrics(run_dir)["Perf/steps_per_s"]}


def every_kth(count: int, every: int) -> list[int]:
    """Every `every`-th of `count` checkpoint indices, and the last."""
    return sorted({*range(0, count, every), count - 1})


def evaluated_indices(count: int, every: int, meets: Callable[[int], bool]) -> list[int]:
    """The checkpoint indices to evaluate, asking `meets(index)` once per index: every `every`-th
    and the last; then the ones skipped just before the first that met the bar, in order, until one
    meets it. So the first index meeting the bar is exact (after the last evaluated one missing it)."""
    coarse = every_kth(count, every)
    met = {index: meets(index) for index in coarse}
    first = next((index for index in coarse if met[index]), None)
    if first is not None and first > 0:
        for index in range(coarse[coarse.index(first) - 1] + 1, first):
            met[index] = meets(index)
            if met[index]:
                break
    return sorted(met)


def eval_curve(run_dir: Path, bar: Bar, every: int = 1, device: str | None = None) -> list[dict[str, Any]]:
    """One row per checkpoint of `evaluated_indices`, printed as it comes and written to
    RUN_DIR/eval_curve.csv in iteration order."""
    checkpoints = sorted((iteration_of(p), p) for p in run_checkpoints(run_dir))
    if not checkpoints:
        raise UserInputError(f"{run_dir} holds no checkpoint (model_*.pt) to evaluate")
    minutes = minutes_by_iteration(run_dir)
    env = eval_env(read_config(run_dir / "config.json"), None, device)
    rows: dict[int, dict[str, Any]] = {}
    print(f"{'iter':>6} {'min':>6} {'lin m/s':>8} {'yaw rad/s':>9} {'falls':>6}  bar")

    def meets(index: int) -> bool:
        iteration, path = checkpoints[index]
        m = evaluate(env, path).overall
        row: dict[str, Any] = {
            "iteration": iteration,
            "minutes": round(minutes.get(iteration, float("nan")), 2),
            **m,
        }
        row["bar"] = bar.met(m)
        rows[index] = row
        errors = f"{number_cell(m['lin_vel_error'], 8, 3)} {number_cell(m['yaw_rate_error'], 9, 3)}"
        print(
            f"{iteration:6d} {row['minutes']:6.2f} {errors} {100 * m['fall_rate']:5.1f}%  "
            f"{'met' if row['bar'] else '-'}",
            flush=True,
        )
        return row["bar"]

    ordered = [rows[index] for index in evaluated_indices(len(checkpoints), every, meets)]
    with open(run_dir / "eval_curve.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(ordered[0]))
        writer.writeheader()
        writer.writerows(ordered)
    return ordered


def first_met(rows: list[dict[str, Any]]) -> dict[str, Any] | None:
    return next((r for r in rows if r["bar"]), None)


def holds_after_first(rows: list[dict[str, Any]]) -> bool | None:
    """Whether every evaluated checkpoint after the first meeting the bar meets it too (None: never met)."""
    first = first_met(rows)
    if first is None:
        return None
    return all(r["bar"] for r in rows if r["iteration"] > first["iteration"])


def to_bar(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One run's result from its `eval_curve` rows: the minutes and iteration of the first checkpoint
    meeting the bar (None: none did) and whether every later evaluated one held it."""
    first = first_met(rows)
    return {
        "minutes_to_bar": first["minutes"] if first else None,
        "iteration_to_bar": first["iteration"] if first else None,
        "holds_after": holds_after_first(rows),
    }


def over_seeds(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Median and worst minutes and iterations to the bar over the seeds of one setting (rows of
    `to_bar`); a seed that never met the bar makes the worst "not met" (and the median, when it is
    half of them or more)."""

    def shown(value: float) -> float | str:
        return "not met" if math.isinf(value) else round(value, 2)

    def median_and_worst(key: str) -> tuple[float | str, float | str]:
        values = sorted(math.inf if r[key] is None else r[key] for r in rows)
        return shown(statistics.median(values)), shown(values[-1])

    median_minutes, worst_minutes = median_and_worst("minutes_to_bar")
    median_iterations, worst_iterations = median_and_worst("iteration_to_bar")
    return {
        "seeds": len(rows),
        "median_minutes_to_bar": median_minutes,
        "worst_minutes_to_bar": worst_minutes,
        "median_iterations_to_bar": median_iterations,
        "worst_iterations_to_bar": worst_iterations,
        "every_seed_holds": all(r["holds_after"] for r in rows),
    }
