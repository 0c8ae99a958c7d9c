"""PPO's training loop: rsl_rl's OnPolicyRunner, with atomic, self-describing checkpoints, our
progress logger, and a rollout whose policy steps, like the update's mini-batch steps, replay from
CUDA graphs."""

from __future__ import annotations

import contextlib
import functools
import io
from pathlib import Path
from typing import Any

import rsl_rl.runners
import torch

import locomotion
from locomotion.algos.ppo import rsl_rl_cfg
from locomotion.config import TaskConfig
from locomotion.distributed import init_process_group, ranks
from locomotion.sim.capture import CapturedStep
from locomotion.sim.device import device_clock
from locomotion.train.checkpoint import checkpoint_meta, restore_state, save_atomic
from locomotion.train.interrupt import Interrupt
from locomotion.train.logger import EpisodeReturns, ProgressLogger, RunWriter
from locomotion.train.vecenv import RslRlVecEnv


def _runner_cfg(task: TaskConfig) -> dict[str, Any]:
    """rsl_rl's runner dict: PPO's part (`rsl_rl_cfg`) and the loop's, our logger among it."""
    loop = {
        "save_interval": task.algo.ppo.save_interval,
        "logger": {"class_name": f"{RunWriter.__module__}:RunWriter"},
    }
    return rsl_rl_cfg(task) | loop


class OnPolicyRunner(rsl_rl.runners.OnPolicyRunner):
    """OnPolicyRunner whose checkpoints are atomic and self-describing, with our progress logger, and
    whose rollout replays each policy step (act, env step, store) from CUDA graphs, and PPO's update
    each mini-batch step.

    rsl_rl's own loop waits for the GPU at every step (its NaN check and episode bookkeeping read
    values back to the host), so ours keeps those on the device and reads them once per iteration.
    """

    current_learning_iteration: int
    name = "ppo"  # the registry's algorithm this loop drives (rsl_rl's PPO, `algos/ppo.py`)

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
            super().__init__(env, _runner_cfg(env.env.cfg), log_dir=str(run_dir), device=device)
        self.meta = checkpoint_meta(env.env, self.name)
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
        # NCCL's collectives inside a capture are untested here: updates across GPUs stay eager
        replay_update = graph and env.env.cfg.algo.ppo.update_graph and not self.alg.is_multi_gpu
        self.alg.mini_batch_step = CapturedStep(
            self.alg.mini_batch_step,
            device,
            enabled=replay_update,
            remedy="start the run with --set algo.ppo.update_graph=false, or run it with --eager",
        )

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
        the tests run two processes, the same ranks over gloo (no local rank: only the CUDA path
        picks a device by it)."""
        where = ranks()
        if self.device.startswith("cuda") or not where.distributed:
            super()._configure_multi_gpu()
            return
        self.gpu_world_size, self.gpu_global_rank = where.world_size, where.rank
        self.is_distributed = True
        self.cfg["multi_gpu"] = {"global_rank": where.rank, "world_size": where.world_size}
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
        load = functools.partial(self.alg.load, load_cfg=None, strict=True)
        self.current_learning_iteration = restore_state(checkpoint, path, self.name, load)

    def purge_logs_from(self, iteration: int) -> None:
        """A resumed run's TensorBoard hides the events a killed run logged at `iteration` and after."""
        self.cfg["logger"]["purge_step"] = iteration  # rsl_rl passes the logger table to RunWriter
