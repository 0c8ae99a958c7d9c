"""Train several algorithms on one task, one after another, and compare their minutes to a bar.

    python tools/race_to_bar.py go1-flat ppo:1.5 td3:5 sac:5 --out /tmp/race [--num-envs 4096]
        [--every 2] [--bar-lin 0.15 --bar-yaw 0.2 --bar-falls 0.02] [--set KEY=VALUE ...]

Each ALGO:MINUTES trains in its own `locomotion train` process (its log in OUT/ALGO/train.log), then
its checkpoints are evaluated as `tools/eval_curve.py --every K` does. The table printed last, also in
OUT/race.csv, gives each run's minutes to the bar, its last checkpoint's errors, and its median
env-steps/s and gradient updates/s over the second half of its iterations (past warm-up and the
replay buffer's filling), so that all figures come from one machine in one invocation.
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

from eval_curve import add_bar_options, bar_from, eval_curve, first_met

from locomotion.cli.common import check_output_dir
from locomotion.cli.train import ALGORITHMS
from locomotion.config import load_task
from locomotion.errors import UserInputError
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
    first, last = first_met(rows), rows[-1]
    return {
        "algo": json.loads((run_dir / "run.json").read_text())["algo"],
        "minutes_trained": round(metrics["Perf/steps_per_s"][-1][1] / 60, 2),
        "minutes_to_bar": first["minutes"] if first else None,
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

    table = []
    for algo, minutes in args.runs:
        run_dir = args.out / algo
        run_dir.mkdir(parents=True, exist_ok=True)
        command = [sys.executable, "-m", "locomotion", "train", args.task, "--algo", algo]
        command += ["--minutes", minutes, "--num-envs", str(args.num_envs), "--run-dir", str(run_dir)]
        command += [item for value in args.set for item in ("--set", value)]
        print(f"== {algo}: training for {minutes} min", flush=True)
        with open(run_dir / "train.log", "w") as log:
            if subprocess.run(command, stdout=log, stderr=subprocess.STDOUT).returncode != 0:
                raise SystemExit(f"{algo} training failed; see {run_dir / 'train.log'}")
        table.append(race_row(run_dir, eval_curve(run_dir, bar_from(args), args.every)))

    with open(args.out / "race.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(table[0]))
        writer.writeheader()
        writer.writerows(table)
    print()
    print(" | ".join(table[0]))
    for row in table:
        print(" | ".join(str(value) for value in row.values()))


if __name__ == "__main__":
    main()
