"""`locomotion bench`: physics and policy-step throughput with zero or random actions."""

from __future__ import annotations

import argparse

from locomotion.cli.common import add_env_options, device_and_envs, formatter, positive


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench", help="time the batched simulator with zero or random actions", formatter_class=formatter()
    )
    p.add_argument("--robot", default="go1", help="bundled robot name or descriptor .toml path")
    p.add_argument("--steps", type=positive, default=200, help="policy steps to time")
    p.add_argument("--decimation", type=positive, default=4, help="physics substeps per policy step")
    p.add_argument(
        "--policy",
        choices=("zero", "random"),
        default="random",
        help="actions: zero (the default pose held) or random (uniform in ±1 each step)",
    )
    add_env_options(p, "worlds (default: 4096 on CUDA, 64 on CPU)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from locomotion.robot import load_robot

    robot = load_robot(args.robot)
    device, num_envs = device_and_envs(args)
    from locomotion.bench import run_bench  # heavy: once the input is checked (locomotion/cli/__init__.py)

    result = run_bench(robot, num_envs, args.steps, device, args.decimation, args.policy)
    print(
        f"robot {result.robot}  policy {result.policy}  device {result.device}  worlds {result.num_envs}  "
        f"steps {result.steps}"
    )
    print(f"physics steps/s  {result.physics_steps_per_s:,.0f}")
    print(f"env steps/s      {result.env_steps_per_s:,.0f}   (policy at {1 / result.policy_dt:.0f} Hz)")
