"""`locomotion play`: run a policy headless and print its tracking, or watch it in the browser (--viewer);
optionally record a rollout file or a video. `--policy zero|random` runs no network, to check a robot."""

from __future__ import annotations

import argparse
from pathlib import Path

from locomotion.cli.common import (
    TARGET_HELP,
    add_eager_option,
    add_env_options,
    add_server_options,
    check_output_file,
    device_and_envs,
    formatter,
    positive,
)
from locomotion.cli.replay import add_video_options, prepare_video, render_video
from locomotion.errors import UserInputError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "play", help="run a trained policy and print its tracking", formatter_class=formatter()
    )
    p.add_argument("task", metavar="TASK_OR_RUN", help=TARGET_HELP)
    p.add_argument(
        "--checkpoint",
        type=Path,
        help="model_<i>.pt (default: a run's newest checkpoint, or the task's bundled policy)",
    )
    p.add_argument(
        "--policy",
        choices=("zero", "random"),
        help="no checkpoint: zero actions (the default pose held) or random ones (uniform in ±1 each "
        "step), to check a new robot",
    )
    add_env_options(p, "robots (default: 16; 4 with --viewer on the CPU)")
    p.add_argument(
        "--steps",
        type=positive,
        default=500,
        help="policy steps to run (without --viewer); tracking errors count after 1 s, or half the steps",
    )
    p.add_argument("--record", type=Path, metavar="FILE", help="write the rollout to FILE (.npz) for replay")
    p.add_argument("--viewer", action="store_true", help="watch in the browser until Ctrl-C")
    add_eager_option(p)
    add_server_options(p)
    add_video_options(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    if args.video:
        if args.viewer:
            raise UserInputError("give --viewer or --video, not both")
        prepare_video(args)  # before mujoco is imported
    if args.policy and args.checkpoint:
        raise UserInputError(
            f"--policy {args.policy} runs no checkpoint; drop --checkpoint {args.checkpoint}"
        )
    if args.policy and args.task.endswith(".pt"):
        raise UserInputError(
            f"--policy {args.policy} runs no checkpoint; give the task or the run directory of {args.task}"
        )
    from locomotion.cli.runs import task_and_checkpoint, task_of

    if args.policy:
        task, source = task_of(args.task), args.policy
    else:
        task, source = task_and_checkpoint(args.task, args.checkpoint)  # a bad file fails now
    if args.record:
        check_output_file(args.record, ".npz")
    if args.viewer:
        from locomotion.viewer.env_source import watch  # viser loads only when it serves

        device, num_envs = device_and_envs(args, cpu=4, gpu=16)
        watch(task, source, num_envs, device, args.host, args.port, args.record)
        return
    device, num_envs = device_and_envs(args, cpu=16, gpu=16)
    if args.video and args.robot >= num_envs:
        raise UserInputError(f"--robot {args.robot}: there are robots 0..{num_envs - 1} (--num-envs)")
    from locomotion.play import play  # heavy: once the input is checked (locomotion/cli/__init__.py)

    recording = bool(args.record or args.video)
    metrics, rollout = play(task, source, num_envs, args.steps, device, recording, graph=not args.eager)
    print(f"play {task.name}  {_policy_label(source)}  robots {num_envs}  steps {args.steps}")
    print(f"  lin-vel error  {metrics['lin_vel_error']:.3f} m/s")
    print(f"  yaw-rate error {metrics['yaw_rate_error']:.3f} rad/s")
    print(f"  fell           {100 * metrics['fall_rate']:.1f}% of robots")
    if args.record and rollout is not None:
        rollout.save(args.record)
        print(f"  recorded       {args.record}")
    if args.video and rollout is not None:
        render_video([rollout], [task.name], args)


def _policy_label(source: Path | str) -> str:
    return f"checkpoint {source}" if isinstance(source, Path) else f"policy {source}"
