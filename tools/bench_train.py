"""Training throughput of a checkout: `locomotion train` for a few iterations, timed as a user runs it.

    python tools/bench_train.py go1-flat --num-envs 4096 --iterations 40 [--repo DIR] [--eager]

Runs `python -m locomotion train TASK` from the checkout at --repo (default: this one), so that a
baseline commit (`git worktree add`) and HEAD can be measured on the same machine back to back.
Prints one JSON line: the medians over the iterations after the first `--skip` (warm-up, capture)
of env steps/s, collection and learning seconds per iteration, collection-only env steps/s, and
the seconds from the command's start to the end of iteration 0.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from locomotion.train.logger import METRICS_CSV, read_metrics  # noqa: E402


def first_iteration_logged(metrics: Path) -> bool:
    if not metrics.exists():
        return False
    lines = metrics.read_text().splitlines()
    return any(line.startswith("0,") for line in lines[1:])


def bench(args: argparse.Namespace) -> dict:
    repo = args.repo.resolve()
    # stderr to a file, not a pipe: a pipe nobody reads until the end would stall a talkative run
    with tempfile.TemporaryDirectory() as tmp, tempfile.TemporaryFile() as errors:
        run_dir = Path(tmp) / "run"
        command = [
            sys.executable, "-m", "locomotion", "train", args.task, "--num-envs", str(args.num_envs),
            "--iterations", str(args.iterations), "--run-dir", str(run_dir),
            *(["--eager"] if args.eager else []), *(f"--set={item}" for item in args.overrides),
        ]  # fmt: skip
        env = os.environ | {"PYTHONPATH": os.pathsep.join([str(repo), os.environ.get("PYTHONPATH", "")])}
        start = time.monotonic()
        process = subprocess.Popen(command, cwd=repo, env=env, stdout=subprocess.DEVNULL, stderr=errors)
        to_first = None
        while process.poll() is None:
            if to_first is None and first_iteration_logged(run_dir / METRICS_CSV):
                to_first = time.monotonic() - start
            time.sleep(0.05)
        if process.returncode != 0:
            errors.seek(0)
            sys.exit(f"train failed ({process.returncode}): {errors.read().decode()[-2000:]}")
        metrics = read_metrics(run_dir)

    def median(tag: str) -> float:
        return statistics.median(value for it, _, value in metrics[tag] if it >= args.skip)

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=repo, capture_output=True, text=True)
    return {
        "task": args.task,
        "num_envs": args.num_envs,
        "commit": commit.stdout.strip(),
        "eager": args.eager,
        "env_steps_per_s": round(median("Perf/steps_per_s")),
        "collection_steps_per_s": round(median("Perf/collection_steps_per_s")),
        "collection_s": round(median("Perf/collection_time"), 4),
        "learning_s": round(median("Perf/learning_time"), 4),
        "seconds_to_iteration_0": round(to_first, 1) if to_first is not None else None,
        "iterations": args.iterations,
    }


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("task")
    parser.add_argument("--num-envs", type=int, default=4096)
    parser.add_argument("--iterations", type=int, default=40)
    parser.add_argument("--skip", type=int, default=10, help="iterations left out of the medians")
    parser.add_argument("--repo", type=Path, default=ROOT, help="the checkout to run (default: this one)")
    parser.add_argument("--eager", action="store_true", help="pass --eager (a baseline without it fails)")
    parser.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    if args.skip >= args.iterations:
        parser.error(f"--skip {args.skip} leaves no iteration of --iterations {args.iterations}")
    print(json.dumps(bench(args)), flush=True)


if __name__ == "__main__":
    main()
