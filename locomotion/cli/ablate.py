"""`locomotion ablate`: train and compare the variants of one config key, over several seeds."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from locomotion.algos import ALGORITHMS, DEFAULT_ALGORITHM
from locomotion.cli.common import (
    add_env_options,
    add_overrides,
    check_output_dir,
    device_and_envs,
    formatter,
    positive,
    positive_float,
)
from locomotion.errors import UserInputError

DEFAULT_ITERATIONS = 500


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "ablate",
        help="train every value of a config key x seed, evaluate, and report",
        formatter_class=formatter(),
        description="Trains each variant x seed one after another, evaluates each (the terrain matrix "
        "on terrain tasks), and writes report.md with learning curves, terrain level over time, "
        "heatmaps and a final table; with --bar, each variant's minutes and iterations to that bar over "
        "the seeds. Re-run with the same --out to skip finished runs.",
    )
    p.add_argument("task", help="bundled task name or task .toml path")
    p.add_argument("--vary", required=True, metavar="KEY=V1,V2", help="the config key and its values")
    p.add_argument("--seeds", type=positive, default=1, help="seeds per variant")
    p.add_argument(
        "--algo", choices=list(ALGORITHMS), default=DEFAULT_ALGORITHM, help="the algorithm of every run"
    )
    budget = p.add_mutually_exclusive_group()
    budget.add_argument(
        "--iterations", type=positive, help=f"training iterations per run (default: {DEFAULT_ITERATIONS})"
    )
    budget.add_argument("--minutes", type=positive_float, help="training time per run")
    p.add_argument(
        "--bar",
        metavar="LIN,YAW,FALLS",
        help="also find each run's first checkpoint with lin-vel error <= LIN m/s, yaw-rate error <= YAW "
        "rad/s and falls <= FALLS (e.g. 0.15,0.2,0.02), and whether every later one holds it; the report "
        "gives the median and worst minutes and iterations to it (checkpoints come every "
        "algo.<algo>.save_interval iterations: --set it to 10 or 20 to resolve a minute)",
    )
    p.add_argument(
        "--bar-every",
        type=positive,
        help="with --bar, evaluate every K-th checkpoint (and the last), then the ones before the first "
        "meeting it (default: 1, every one)",
    )
    p.add_argument("--out", type=Path, help="report folder (default: ablations/<task>/<key>)")
    add_env_options(p, "envs per run (default: 4096 on CUDA, 64 on CPU)")
    add_overrides(p)  # every variant's, before the varied key
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from locomotion.ablation import Ablation, check_variants, parse_vary
    from locomotion.bar import parse_bar
    from locomotion.config import load_task

    key, values = parse_vary(args.vary)
    if args.bar is None and args.bar_every is not None:
        raise UserInputError(f"--bar-every {args.bar_every} is for --bar, which was not given")
    bar = parse_bar(args.bar) if args.bar is not None else None
    check_variants(args.task, tuple(args.overrides), key, values, args.algo)  # before the device's note
    task = load_task(args.task)
    out = args.out or Path("ablations") / task.name / key
    check_output_dir(out)
    device, num_envs = device_and_envs(args)
    ablation = Ablation(
        task_name=args.task,
        key=key,
        values=values,
        seeds=args.seeds,
        iterations=None if args.minutes else (args.iterations or DEFAULT_ITERATIONS),
        minutes=args.minutes,
        out=out,
        device=device,
        num_envs=num_envs,
        overrides=tuple(args.overrides),
        algo=args.algo,
        bar=bar,
        bar_every=args.bar_every or 1,
    )
    ablation.check_finished_runs()  # their settings hold the env count: so after the device
    # heavy: once the input is checked (locomotion/cli/__init__.py)
    from locomotion.ablate import run_ablation
    from locomotion.train.interrupt import Interrupted

    try:
        report = run_ablation(ablation)
    except Interrupted as stop:
        print(
            f"\nlocomotion ablate: interrupted ({stop.signal_name}); run the same command again to go on "
            "(finished runs are skipped, the interrupted one starts over)",
            file=sys.stderr,
        )
        raise SystemExit(128 + stop.signum) from None
    print(f"wrote {report}")
