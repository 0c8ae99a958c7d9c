"""`train`: PPO through rsl_rl's OnPolicyRunner, or SAC, TD3 and DDPG (`locomotion/algos/`), with atomic
checkpoints, safe resume, a time budget and a checkpoint on Ctrl-C or SIGTERM.

A run directory holds:
  config.json   the resolved task config          run.json     algorithm, seed, envs, device
  model_<i>.pt  checkpoints after iteration i      metrics.csv  every logged scalar
  events.*      TensorBoard (or wandb/: W&B)       git/         code state, from rsl_rl (--log-git-diff)
"""

from __future__ import annotations

import contextlib
import io
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from rsl_rl.runners import OnPolicyRunner

import locomotion
from locomotion.algos.offpolicy import OffPolicyRunner
from locomotion.checked_dataclasses import to_dict
from locomotion.config import TaskConfig, save_config
from locomotion.env.env import LocomotionEnv
from locomotion.errors import UserInputError
from locomotion.files import write_text_atomic
from locomotion.sim.capture import CapturedStep
from locomotion.train.checkpoint import (
    latest_checkpoint,
    newest_readable_checkpoint,
    remove_partial_saves,
    save_atomic,
)
from locomotion.train.distributed import Ranks, init_process_group, ranks
from locomotion.train.interrupt import Interrupt, Interrupted
from locomotion.train.logger import (
    BudgetReached,
    EpisodeReturns,
    ProgressLogger,
    device_clock,
    truncate_metrics,
)
from locomotion.train.ppo import rsl_rl_cfg
from locomotion.train.run_dir import new_run_dir
from locomotion.train.vecenv import RslRlVecEnv
from locomotion.train.wandb_sink import LoggerSettings

CHECKPOINT_FORMAT = 1


@dataclass(frozen=True)
class TrainRequest:
    """What `locomotion train` was asked for. Exactly one of iterations/minutes is set."""

    task: TaskConfig
    run_dir: Path
    num_envs: int
    device: str | None
    seed: int
    iterations: int | None
    minutes: float | None
    resume: bool = False
    algo: str = "ppo"  # ppo (rsl_rl), sac, td3 or ddpg
    graph: bool = True  # replay each policy step from CUDA graphs (on CUDA); False: eager
    log_git_diff: bool = False  # rsl_rl's git/<repo>.diff of the code's repositories (PPO)
    logging: LoggerSettings = field(default_factory=LoggerSettings)  # TensorBoard or W&B, beside metrics.csv


def checkpoint_meta(env: LocomotionEnv, algo: str) -> dict[str, Any]:
    """What play, eval and export need to rebuild and describe the policy, without the training code."""
    layout = {
        group: [{"name": s.name, "size": s.size, "scale": s.scale} for s in slices]
        for group, slices in env.observations.layout.items()
    }
    scene = env.sim.scene
    return {
        "format": CHECKPOINT_FORMAT,
        "algo": algo,
        "task": env.cfg.name,
        "config": json.dumps(to_dict(env.cfg)),
        "obs_layout": json.dumps(layout),
        "obs_history": json.dumps({g: c.history for g, c in env.cfg.observations.items()}),
        "joint_names": list(scene.joints.names),
        "default_joint_pos": [float(q) for q in scene.joints.default_pos],
        "action_scale": float(scene.robot.action_scale),
        "policy_dt": float(env.step_dt),
    }


class Runner(OnPolicyRunner):
    """OnPolicyRunner whose checkpoints are atomic and self-describing, with our progress logger, and
    whose rollout replays each policy step (act, env step, store) from CUDA graphs.

    rsl_rl's own loop waits for the GPU at every step (its NaN check and episode bookkeeping read
    values back to the host), so ours keeps those on the device and reads them once per iteration.
    """

    current_learning_iteration: int

    def __init__(
        self,
        env: RslRlVecEnv,
        run_dir: Path,
        device: str,
        deadline: float | None,
        graph: bool = True,
        interrupt: Interrupt | None = None,
        log_git_diff: bool = False,
    ):
        with contextlib.redirect_stdout(io.StringIO()):  # rsl_rl prints both networks in full
            super().__init__(env, rsl_rl_cfg(env.env.cfg), log_dir=str(run_dir), device=device)
        self.meta = checkpoint_meta(env.env, "ppo")
        self.logger = ProgressLogger(
            log_dir=str(run_dir),
            cfg=self.cfg,
            env_cfg=env.cfg,
            num_envs=env.num_envs,
            is_distributed=self.is_distributed,
            gpu_world_size=self.gpu_world_size,
            gpu_global_rank=self.gpu_global_rank,
            device=device,
            task_name=env.env.cfg.name,
            deadline=deadline,
            interrupt=interrupt,
            log_git_diff=log_git_diff,
        )
        if log_git_diff:
            self.add_git_repo_to_log(locomotion.__file__)
        self.episodes = EpisodeReturns(env.num_envs, device)
        self.obs = env.get_observations().clone()  # the policy's input, written in place every step
        self._non_finite = torch.zeros((), dtype=torch.bool, device=device)
        self.policy_step = CapturedStep(self._policy_step, device, [env.env.generator], enabled=graph)

    def _policy_step(self) -> None:
        """Act on `obs`, step every env, store the transition (with rsl_rl's timeout bootstrap)."""
        actions = self.alg.act(self.obs)
        obs, rewards, dones, extras = self.env.step(actions)
        self.alg.process_env_step(obs, rewards, dones, extras)
        self.episodes.step(rewards, dones)
        finite = [torch.isfinite(rewards).all(), *(torch.isfinite(v).all() for v in obs.values())]
        self._non_finite |= ~torch.stack(finite).all()
        self.obs.update_(obs)

    def learn(self, num_learning_iterations: int, init_at_random_ep_len: bool = False) -> None:
        """rsl_rl's training loop: collect `num_steps_per_env` steps, compute returns, update, log,
        checkpoint every `save_interval` iterations and after the last."""
        if init_at_random_ep_len:  # spreads the time limits out
            self.env.episode_length_buf = torch.randint_like(
                self.env.episode_length_buf, high=int(self.env.max_episode_length)
            )
        self.obs.update_(self.env.get_observations())  # a resume reset the envs
        self.alg.train_mode()
        if self.is_distributed:
            self.alg.broadcast_parameters()
        self.logger.init_logging_writer()
        start_it = self.current_learning_iteration
        total_it = start_it + num_learning_iterations
        for it in range(start_it, total_it):
            start = device_clock(self.device)
            with torch.inference_mode():
                for _ in range(self.cfg["num_steps_per_env"]):
                    self.policy_step()
                self.alg.compute_returns(self.obs)
            collected = device_clock(self.device)
            loss_dict = self.alg.update()
            learned = device_clock(self.device)
            self.current_learning_iteration = it
            if self._non_finite.item():
                raise RuntimeError(f"the env returned non-finite observations or rewards at iteration {it}")
            self.logger.log(
                it=it,
                start_it=start_it,
                total_it=total_it,
                collect_time=collected - start,
                learn_time=learned - collected,
                loss_dict=loss_dict,
                learning_rate=self.alg.learning_rate,
                action_std=self.alg.get_policy().output_std,
                scalars=self.env.env.read_log() | self.episodes.read(),
            )
            if self.logger.writer is not None and it % self.cfg["save_interval"] == 0:
                self.save(str(Path(self.logger.log_dir) / f"model_{it}.pt"))
        if self.logger.writer is not None:
            self.save(str(Path(self.logger.log_dir) / f"model_{self.current_learning_iteration}.pt"))
            self.logger.stop_logging_writer()

    def _configure_multi_gpu(self) -> None:
        """rsl_rl's own multi-GPU setup (NCCL, one GPU per LOCAL_RANK) on CUDA. On the CPU, where
        the tests run two processes, the same ranks over gloo."""
        where = ranks()
        if self.device.startswith("cuda") or not where.distributed:
            super()._configure_multi_gpu()
            return
        self.gpu_world_size, self.gpu_global_rank, self.gpu_local_rank = where.world_size, where.rank, 0
        self.is_distributed = True
        self.cfg["multi_gpu"] = {"global_rank": where.rank, "local_rank": 0, "world_size": where.world_size}
        init_process_group(self.device)

    def save(self, path: str, infos: dict | None = None) -> None:
        """Checkpoint after iteration `current_learning_iteration`: models, optimizer (with the
        adaptive learning rate), observation normalizers, the curricula (rank 0's) and the meta
        that describes them."""
        checkpoint = self.alg.save() | {
            "iter": self.current_learning_iteration,
            "meta": self.meta,
            "curricula": self.env.env.curriculum_state(),
        }
        save_atomic(checkpoint, Path(path))
        if self.logger.writer is not None:
            self.logger.writer.save_model(path, self.current_learning_iteration)

    def restore(self, checkpoint: dict[str, Any], path: Path) -> None:
        """Continue after the checkpoint's iteration with its weights, optimizer and normalizers."""
        if checkpoint["meta"].get("algo") != "ppo":
            raise UserInputError(f"{path} holds a {checkpoint['meta'].get('algo')!r} policy, not PPO")
        try:
            self.alg.load(checkpoint, None, strict=True)
        except (RuntimeError, KeyError, ValueError) as e:
            first_line = str(e).strip().splitlines()[0]
            raise UserInputError(f"Checkpoint {path} does not fit this task: {first_line}") from None
        self.current_learning_iteration = checkpoint["iter"] + 1

    def purge_logs_from(self, iteration: int) -> None:
        """A resumed run's TensorBoard hides the events a killed run logged at `iteration` and after."""
        self.cfg["logger"]["purge_step"] = iteration  # rsl_rl passes the logger table to RunWriter


def check_request(request: TrainRequest) -> None:
    """What the config alone cannot check, because it depends on the number of envs."""
    ppo = request.task.algo.ppo
    transitions = request.num_envs * ppo.num_steps_per_env
    if request.algo == "ppo" and ppo.num_mini_batches > transitions:
        raise UserInputError(
            f"algo.ppo.num_mini_batches must be <= num_envs × num_steps_per_env = {transitions}, "
            f"got {ppo.num_mini_batches}"
        )


def train(request: TrainRequest) -> Path | None:
    """Run (or resume) training; returns the last checkpoint written. Under torchrun every rank
    calls this with its own envs; only rank 0 writes the run directory (and returns a path).

    A new run's directory is made once its envs and learner are built, and removed again if the
    run fails before its first checkpoint. Ctrl-C or SIGTERM stops after the current iteration,
    which is checkpointed, with `Interrupted`. A resume starts from the newest readable checkpoint
    (from iteration 0 when there is none yet) and drops what was logged after it."""
    check_request(request)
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
    runner: Runner | OffPolicyRunner
    if request.algo == "ppo":
        vecenv = RslRlVecEnv(env)
        runner = Runner(vecenv, run_dir, env.device, deadline, request.graph, interrupt, request.log_git_diff)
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


def _resume(runner: Runner | OffPolicyRunner, env: LocomotionEnv, run_dir: Path, where: Ranks) -> None:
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


def _learn(
    runner: Runner | OffPolicyRunner, request: TrainRequest, interrupt: Interrupt, where: Ranks
) -> None:
    """`runner.learn`, with signals caught between iterations; the iteration that a budget or a
    signal ended is checkpointed (SAC and TD3 save it themselves)."""
    iterations = request.iterations if request.iterations is not None else 1_000_000_000
    try:
        with interrupt:
            runner.learn(iterations, init_at_random_ep_len=True)
    except (BudgetReached, Interrupted) as stop:  # raised on every rank at the same iteration
        checkpoint = request.run_dir / f"model_{stop.iteration}.pt"
        if isinstance(runner, Runner) and where.is_main:
            runner.current_learning_iteration = stop.iteration
            runner.save(str(checkpoint))
        if isinstance(stop, Interrupted):
            stop.checkpoint = checkpoint if where.is_main else None
            raise
    finally:
        if isinstance(runner, Runner) and runner.logger.writer is not None:
            runner.logger.writer.stop()
