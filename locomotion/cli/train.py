"""`locomotion train`: PPO, SAC, TD3 or DDPG on a task, or the continuation of a killed run with --resume.

Ctrl-C or SIGTERM stops after the current iteration with a checkpoint and prints the command that
continues the run (a second Ctrl-C stops at once); the exit code is 128 + the signal's number."""

from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
from pathlib import Path
from typing import NoReturn

from locomotion.algos import ALGORITHMS, DEFAULT_ALGORITHM
from locomotion.cli.common import (
    add_eager_option,
    add_env_options,
    add_overrides,
    check_output_dir,
    device_and_envs,
    formatter,
    positive,
    positive_float,
)
from locomotion.errors import UserInputError
from locomotion.train.request import TrainRequest
from locomotion.train.wandb_sink import LOGGERS, LoggerSettings, new_wandb_id

DEFAULT_ITERATIONS = 1000


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train",
        help="train a policy with PPO (rsl_rl), SAC, TD3 or DDPG",
        formatter_class=formatter(),
        description="Train a velocity-tracking policy. Checkpoints, logs (metrics.csv, and TensorBoard "
        "or W&B) and the resolved config go to the run directory. Every task key that --set accepts, "
        "with its type, default and range: `locomotion config TASK`.",
    )
    p.add_argument("task", nargs="?", help="bundled task name (see `locomotion list`) or task .toml path")
    add_env_options(p, "parallel envs (default: 4096 on CUDA, 64 on CPU)")
    p.add_argument(
        "--algo",
        choices=list(ALGORITHMS),
        help=f"{', '.join(ALGORITHMS)} (default: {DEFAULT_ALGORITHM}; a resumed run keeps its own)",
    )
    budget = p.add_mutually_exclusive_group()
    budget.add_argument(
        "--iterations",
        type=positive,
        help=f"PPO iterations (default: {DEFAULT_ITERATIONS}); for SAC, TD3 and DDPG, iterations of "
        "algo.<algo>.steps_per_iteration env steps and their updates",
    )
    budget.add_argument("--minutes", type=positive_float, help="train for this much wall-clock time")
    p.add_argument("--seed", type=int, default=0, help="seed of the networks, envs and randomization")
    add_eager_option(p)
    p.add_argument("--run-dir", type=Path, help="where the run goes (default: runs/<task>/<date_time>)")
    add_overrides(p)
    p.add_argument(
        "--resume",
        type=Path,
        metavar="RUN_DIR",
        help="continue the run in RUN_DIR (or the run of its newest checkpoint) from its last checkpoint",
    )
    p.add_argument(
        "--log-git-diff",
        action="store_true",
        help="write rsl_rl's git/<repo>.diff into the run: the commit, status and uncommitted diff of "
        "the repositories the code runs from (off by default: a shared run folder would hold them)",
    )
    p.add_argument(
        "--logger",
        choices=LOGGERS,
        help="where scalars go besides metrics.csv (default: tensorboard; a resumed run keeps its own); "
        "wandb needs `pip install 'locomotion[wandb]'` and `wandb login`, or WANDB_MODE=offline",
    )
    p.add_argument("--wandb-project", help="W&B project (default: locomotion)")
    p.add_argument("--wandb-entity", help="W&B entity, a user or team (default: the account's default)")
    p.add_argument(
        "--wandb-checkpoints", action="store_true", help="upload every checkpoint to W&B as an artifact"
    )
    p.add_argument(
        "--gpus",
        type=positive,
        metavar="K",
        help="train on K GPUs of this host: starts torchrun with K processes; --num-envs is per GPU",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    if args.gpus and args.gpus > 1:
        from locomotion.distributed import ranks

        if not ranks().distributed:
            _launch_torchrun(args)
    _train(_resume_request(args) if args.resume is not None else _new_request(args))


def _new_request(args: argparse.Namespace) -> TrainRequest:
    from locomotion.config import load_task

    if args.task is None:
        raise UserInputError("Give a TASK to train, or --resume RUN_DIR")
    task = load_task(args.task, tuple(args.overrides))
    from locomotion.distributed import rank_device  # torch: after the task's names and values
    from locomotion.env.terms import check_terms

    check_terms(task)  # before the run dir is made
    logging = _logger_settings(args)
    run_dir = args.run_dir or _default_run_dir(task.name)
    check_output_dir(run_dir)
    if (run_dir / "config.json").exists():
        raise UserInputError(f"{run_dir} already holds a run: continue it with --resume {run_dir}")
    if any(run_dir.glob("model_*.pt")):
        raise UserInputError(f"{run_dir} already holds checkpoints (model_*.pt); give another --run-dir")
    device, num_envs = device_and_envs(args)  # its note after every check that needs no device
    device = rank_device(device)
    return TrainRequest(
        task,
        run_dir,
        num_envs,
        device,
        args.seed,
        _iterations(args),
        args.minutes,
        algo=args.algo or DEFAULT_ALGORITHM,
        graph=not args.eager,
        log_git_diff=args.log_git_diff,
        logging=logging,
    )


def _train(request: TrainRequest) -> None:
    """Train as asked: the simulator and the learners load only here (see locomotion/cli/__init__.py)."""
    from locomotion.cli.runs import command
    from locomotion.distributed import ranks
    from locomotion.train.interrupt import Interrupted
    from locomotion.train.run_dir import has_checkpoint
    from locomotion.train.runner import train

    where = ranks()
    if where.is_main:
        ranks_text = f" x {where.world_size} ranks" if where.distributed else ""
        print(
            f"Training {request.task.name} with {request.algo.upper()}, {request.num_envs} envs{ranks_text} "
            f"on {request.device} -> {request.run_dir}"
        )
    try:
        last = train(request)
    except Interrupted as stop:
        if where.is_main:
            gpus = f" --gpus {where.world_size}" if where.distributed else ""
            print(
                f"\nlocomotion train: interrupted ({stop.signal_name}) after iteration {stop.iteration}, "
                f"saved {stop.checkpoint}\nContinue with:  locomotion train --resume {request.run_dir}{gpus}",
                file=sys.stderr,
            )
        raise SystemExit(128 + stop.signum) from None
    except KeyboardInterrupt:  # a second Ctrl-C: no checkpoint of this iteration, maybe of earlier ones
        if where.is_main and has_checkpoint(request.run_dir):
            print(f"\nContinue from its last checkpoint with:  locomotion train --resume {request.run_dir}")
        raise
    if last is not None:  # the run carries its task: these work for a task file of the user's own too
        print(f"Last checkpoint: {last}")
        print(f"Watch it:  {command('locomotion', 'play', request.run_dir)}")
        print(f"Evaluate it:  {command('locomotion', 'eval', request.run_dir)}")


def _launch_torchrun(args: argparse.Namespace) -> NoReturn:
    """Replace this process by torchrun running the same command on `--gpus` processes. The run
    directory is fixed here, so that every rank agrees on it."""
    import torch

    if args.device == "cpu":
        raise UserInputError("--gpus trains on GPUs; drop --device cpu (or run torchrun yourself)")
    available = torch.cuda.device_count()
    if args.gpus > available:
        raise UserInputError(
            f"--gpus {args.gpus} needs {args.gpus} CUDA devices; this machine has {available}"
        )
    argv = sys.argv[1:]
    i = next(k for k, a in enumerate(argv) if a == "--gpus" or a.startswith("--gpus="))
    del argv[i : i + (1 if "=" in argv[i] else 2)]
    if args.resume is None and args.run_dir is None:
        from locomotion.config import load_task

        if args.task is None:
            raise UserInputError("Give a TASK to train, or --resume RUN_DIR")
        argv += ["--run-dir", str(_default_run_dir(load_task(args.task, tuple(args.overrides)).name))]
    command = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        f"--nproc-per-node={args.gpus}",
        "-m",
        "locomotion",
    ]
    os.execv(sys.executable, [*command, *argv])


def _default_run_dir(task_name: str) -> Path:
    return Path("runs") / task_name / datetime.datetime.now().strftime("%Y-%m-%d_%H-%M-%S")


def _logger_settings(args: argparse.Namespace) -> LoggerSettings:
    """A new run's logging, from --logger and --wandb-*."""
    wandb_options = [o for o in ("wandb_project", "wandb_entity", "wandb_checkpoints") if getattr(args, o)]
    if args.logger != "wandb" and wandb_options:
        raise UserInputError(f"--{wandb_options[0].replace('_', '-')} needs --logger wandb")
    if args.logger != "wandb":
        return LoggerSettings()
    return LoggerSettings(
        logger="wandb",
        wandb_project=args.wandb_project or LoggerSettings.wandb_project,
        wandb_entity=args.wandb_entity,
        wandb_checkpoints=args.wandb_checkpoints,
        wandb_id=new_wandb_id(),
    )


def _resume_request(args: argparse.Namespace) -> TrainRequest:
    from locomotion.cli.runs import resumed_run
    from locomotion.config import read_config
    from locomotion.distributed import rank_device

    run_dir = resumed_run(args.resume)
    if not (run_dir / "config.json").is_file():
        raise UserInputError(f"--resume {run_dir}: not a run directory (no config.json)")
    check_output_dir(run_dir)  # it gets checkpoints and logs
    if args.overrides:
        raise UserInputError("--set cannot change a run being resumed: its config is in config.json")
    task = read_config(run_dir / "config.json")
    if args.task is not None and args.task != task.name:
        raise UserInputError(f"--resume {run_dir} is a {task.name!r} run, not {args.task!r}")
    try:
        info = json.loads((run_dir / "run.json").read_text())
    except (OSError, ValueError) as e:
        raise UserInputError(f"--resume {run_dir}: cannot read its run.json ({e})") from None
    algo = info.get("algo", DEFAULT_ALGORITHM)
    if args.algo is not None and args.algo != algo:
        raise UserInputError(f"--resume {run_dir} is a {algo} run, not {args.algo}")
    if args.logger or args.wandb_project or args.wandb_entity or args.wandb_checkpoints:
        raise UserInputError(
            f"--resume {run_dir} logs as its run.json says; drop --logger and --wandb-* options"
        )
    logging = LoggerSettings(**info.get("logging", {}))
    device, default_envs = device_and_envs(args)
    device = rank_device(device)
    num_envs = args.num_envs or info.get("num_envs", default_envs)
    seed = info.get("seed", args.seed)
    return TrainRequest(
        task,
        run_dir,
        num_envs,
        device,
        seed,
        _iterations(args),
        args.minutes,
        resume=True,
        algo=algo,
        graph=not args.eager,
        log_git_diff=args.log_git_diff,
        logging=logging,
    )


def _iterations(args: argparse.Namespace) -> int | None:
    """--iterations, else the default unless a --minutes budget is given."""
    return None if args.minutes else (args.iterations or DEFAULT_ITERATIONS)
