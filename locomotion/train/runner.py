"""`train`: an algorithm of `locomotion.algos` driven by its loop (`on_policy.py`: PPO through rsl_rl's
OnPolicyRunner; `off_policy.py`: SAC, TD3 and DDPG), with atomic checkpoints, safe resume, a time
budget and a checkpoint on Ctrl-C or SIGTERM.

A run directory holds:
  config.json   the resolved task config          run.json     algorithm, seed, envs, device
  model_<i>.pt  checkpoints after iteration i      metrics.csv  every logged scalar
  events.*      TensorBoard (or wandb/: W&B)       git/         code state, from rsl_rl (--log-git-diff)
"""

from __future__ import annotations

import contextlib
import json
import time
from dataclasses import asdict
from pathlib import Path

import torch

from locomotion.algos import algorithm
from locomotion.config import save_config
from locomotion.distributed import Ranks, ranks
from locomotion.env.env import LocomotionEnv
from locomotion.files import write_text_atomic
from locomotion.train.checkpoint import (
    checkpoint_meta,
    latest_checkpoint,
    newest_readable_checkpoint,
    remove_partial_saves,
)
from locomotion.train.interrupt import Interrupt, Interrupted
from locomotion.train.logger import BudgetReached, truncate_metrics
from locomotion.train.off_policy import OffPolicyRunner
from locomotion.train.on_policy import OnPolicyRunner
from locomotion.train.request import TrainRequest
from locomotion.train.run_dir import new_run_dir
from locomotion.train.vecenv import RslRlVecEnv

Runner = OnPolicyRunner | OffPolicyRunner


def train(request: TrainRequest) -> Path | None:
    """Run (or resume) training; returns the last checkpoint written. Under torchrun every rank
    calls this with its own envs; only rank 0 writes the run directory (and returns a path).

    A new run's directory is made once its envs and learner are built, and removed again if the
    run fails before its first checkpoint. Ctrl-C or SIGTERM stops after the current iteration,
    which is checkpointed, with `Interrupted`. A resume starts from the newest readable checkpoint
    (from iteration 0 when there is none yet) and drops what was logged after it."""
    entry = algorithm(request.algo)
    entry.load().check(entry.settings(request.task), request.num_envs)  # depends on the number of envs
    run_dir, where = request.run_dir, ranks()
    seed = request.seed + where.rank  # each rank draws its own envs, randomization and exploration
    torch.manual_seed(seed)
    env = LocomotionEnv(request.task, request.num_envs, device=request.device, seed=seed)
    if env.device.startswith("cuda"):
        # TF32 tensor cores for float32 matmuls: several times faster updates of the large critics,
        # with rounding far below the noise of RL's gradients.
        torch.set_float32_matmul_precision("high")
    deadline = time.monotonic() + 60 * request.minutes if request.minutes is not None else None
    interrupt = Interrupt()
    runner: Runner
    if entry.loop == "on_policy":
        vecenv = RslRlVecEnv(env)
        runner = OnPolicyRunner(
            vecenv, run_dir, env.device, deadline, request.graph, interrupt, request.log_git_diff
        )
    else:  # stops at the deadline by itself; BudgetReached below is PPO's
        meta = checkpoint_meta(env, request.algo)
        runner = OffPolicyRunner(env, request.algo, run_dir, deadline, meta, request.graph, interrupt)
    if request.resume:
        _resume(runner, env, run_dir, where)
    with contextlib.ExitStack() as made:
        if where.is_main and not request.resume:
            made.enter_context(new_run_dir(run_dir))
        if where.is_main:
            _write_run_info(request, env, where)
        if where.is_main and not request.resume:  # last: a folder with config.json is a run to resume
            save_config(request.task, run_dir / "config.json")
        _learn(runner, request, interrupt, where)
    if not where.is_main:
        return None
    print()
    return latest_checkpoint(run_dir)


def _resume(runner: Runner, env: LocomotionEnv, run_dir: Path, where: Ranks) -> None:
    """Continue from the newest checkpoint that loads, or from iteration 0 if a kill came before
    the first; the logs lose what came after it."""
    found = newest_readable_checkpoint(run_dir, map_location=env.device)
    if found is None:
        if where.is_main:
            print(f"{run_dir} holds no checkpoint yet: starting over at iteration 0")
    else:
        path, checkpoint, skipped = found
        for line in skipped if where.is_main else []:
            print(line)
        runner.restore(checkpoint, path)
        if "curricula" in checkpoint:
            env.load_curriculum_state(checkpoint["curricula"])
        elif where.is_main:  # written before checkpoints held them
            print(f"{path.name} holds no curriculum state: the curricula start over")
        if where.is_main:
            print(f"Resuming {run_dir} from {path.name}: iteration {runner.current_learning_iteration}")
    start = runner.current_learning_iteration
    if where.is_main:
        truncate_metrics(run_dir, start - 1)
        remove_partial_saves(run_dir)
    runner.purge_logs_from(start)


def _write_run_info(request: TrainRequest, env: LocomotionEnv, where: Ranks) -> None:
    run_info = {
        "algo": request.algo,
        "task": request.task.name,
        "seed": request.seed,
        "num_envs": request.num_envs,  # per rank
        "world_size": where.world_size,
        "device": env.device,
        "graph": request.graph and env.device.startswith("cuda"),
        "logging": asdict(request.logging),
    }
    write_text_atomic(request.run_dir / "run.json", json.dumps(run_info, indent=2) + "\n")


def _learn(runner: Runner, request: TrainRequest, interrupt: Interrupt, where: Ranks) -> None:
    """`runner.learn`, with signals caught between iterations; the iteration that a budget or a
    signal ended is checkpointed (SAC and TD3 save it themselves)."""
    iterations = request.iterations if request.iterations is not None else 1_000_000_000
    loop_ended = False
    try:
        with interrupt:
            runner.learn(iterations, init_at_random_ep_len=True)
        loop_ended = True  # the loop then saved its last iteration and stopped the writer itself
    except (BudgetReached, Interrupted) as stop:  # raised on every rank at the same iteration
        checkpoint = request.run_dir / f"model_{stop.iteration}.pt"
        if isinstance(runner, OnPolicyRunner) and where.is_main:
            runner.current_learning_iteration = stop.iteration
            runner.save(str(checkpoint))
        if isinstance(stop, Interrupted):
            stop.checkpoint = checkpoint if where.is_main else None
            raise
    finally:
        if not loop_ended and isinstance(runner, OnPolicyRunner) and runner.logger.writer is not None:
            runner.logger.writer.stop()
