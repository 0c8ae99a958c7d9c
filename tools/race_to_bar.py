"""Train several algorithms on one task, one seed after another, and compare their minutes to a bar.

    python tools/race_to_bar.py go1-flat ppo:1.5 td3:5 sac:5 --out /tmp/race [--seeds 3]
        [--save-interval 10] [--num-envs 4096] [--every 1]
        [--bar-lin 0.15 --bar-yaw 0.2 --bar-falls 0.02] [--set KEY=VALUE ...]

Each ALGO:MINUTES and seed trains in its own `locomotion train` process (its log in
OUT/ALGO/seed_S/train.log), checkpointing every `--save-interval` iterations, then its checkpoints are
evaluated as `tools/eval_curve.py --every K` does (K = 1: every checkpoint, so minutes to the bar are
exact at the checkpoint interval). The table printed last, also in OUT/race.csv, gives for each run
the minutes and iteration of the first checkpoint meeting the bar, whether every later checkpoint
holds it, the last checkpoint's errors, and the median env-steps/s and gradient updates/s over the
second half of its iterations; then, per algorithm, the median and the worst minutes to the bar over
the seeds. All figures come from one machine in one invocation.
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

from locomotion.algos import ALGORITHMS
from locomotion.cli.common import check_output_dir, positive
from locomotion.config import load_task
from locomotion.errors import UserInputError
from locomotion.time_to_bar import (
    add_bar_options,
    bar_from,
    eval_curve,
    over_seeds,
    to_bar,
)
from locomotion.train.logger import read_metrics


def algo_minutes(text: str) -> tuple[str, str]:
    """An argparse type: ALGO:MINUTES, checked before any run trains."""
    algo, _, minutes = text.partition(":")
    if algo not in ALGORITHMS:
        raise argparse.ArgumentTypeError(f"{text!r}: the algorithm must be one of {', '.join(ALGORITHMS)}")
    try:
        ok = float(minutes) > 0
    except ValueError:
        ok = False
    if not ok:
        raise argparse.ArgumentTypeError(f"{text!r}: give ALGO:MINUTES with MINUTES > 0, e.g. td3:5")
    return algo, minutes


def second_half_median(series: list[tuple[int, float, float]]) -> int | None:
    """The median value over the later half of the iterations; None for a tag never logged."""
    values = [value for _, _, value in series]
    return round(statistics.median(values[len(values) // 2 :])) if values else None


def race_row(run_dir: Path, rows: list[dict[str, Any]]) -> dict[str, Any]:
    metrics = read_metrics(run_dir)
    last = rows[-1]
    run = json.loads((run_dir / "run.json").read_text())
    return {
        "algo": run["algo"],
        "seed": run["seed"],
        "minutes_trained": round(metrics["Perf/steps_per_s"][-1][1] / 60, 2),
        **to_bar(rows),
        "last_lin_vel_error": round(last["lin_vel_error"], 3),
        "last_yaw_rate_error": round(last["yaw_rate_error"], 3),
        "last_fall_rate": round(last["fall_rate"], 3),
        "env_steps_per_s": second_half_median(metrics["Perf/steps_per_s"]),
        "updates_per_s": second_half_median(metrics.get("Perf/updates_per_s", [])),  # SAC and TD3
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("task")
    parser.add_argument("runs", nargs="+", type=algo_minutes, metavar="ALGO:MINUTES")
    parser.add_argument("--out", type=Path, required=True, help="a run directory per algorithm goes here")
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--seeds", type=positive, default=1, help="train each algorithm with seeds 0..K-1")
    parser.add_argument(
        "--save-interval", type=positive, help="iterations between checkpoints (default: the task's)"
    )
    parser.add_argument(
        "--every", type=int, default=1, help="evaluate every K-th checkpoint (and the last), then refine"
    )
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="passed to train")
    add_bar_options(parser)
    args = parser.parse_args()
    try:  # a bad --out, task or --set fails now, not after the first run has trained
        check_output_dir(args.out)
        load_task(args.task, tuple(args.set))
    except UserInputError as e:
        parser.error(str(e))

    table, summaries = [], []
    for algo, minutes in args.runs:
        rows = []
        for seed in range(args.seeds):
            run_dir = args.out / algo / f"seed_{seed}"
            run_dir.mkdir(parents=True, exist_ok=True)
            command = [sys.executable, "-m", "locomotion", "train", args.task, "--algo", algo]
            command += ["--minutes", minutes, "--num-envs", str(args.num_envs), "--seed", str(seed)]
            command += ["--run-dir", str(run_dir)]
            sets = list(args.set)
            if args.save_interval:
                sets.append(f"algo.{algo}.save_interval={args.save_interval}")
            command += [item for value in sets for item in ("--set", value)]
            print(f"== {algo} seed {seed}: training for {minutes} min", flush=True)
            with open(run_dir / "train.log", "w") as log:
                if subprocess.run(command, stdout=log, stderr=subprocess.STDOUT).returncode != 0:
                    raise SystemExit(f"{algo} training failed; see {run_dir / 'train.log'}")
            rows.append(race_row(run_dir, eval_curve(run_dir, bar_from(args), args.every)))
        table += rows
        summaries.append({"algo": algo, **over_seeds(rows)})

    with open(args.out / "race.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(table[0]))
        writer.writeheader()
        writer.writerows(table)
    print()
    for rows in (table, summaries):
        print(" | ".join(rows[0]))
        for row in rows:
            print(" | ".join(str(value) for value in row.values()))
        print()


if __name__ == "__main__":
    main()
