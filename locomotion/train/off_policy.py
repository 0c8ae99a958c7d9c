"""The off-policy training loop that SAC, TD3 and DDPG share: collect, replay, update, log, checkpoint.

One iteration is `steps_per_iteration` steps of every env, each stored in the replay buffer, then
`steps_per_iteration × updates_per_step` gradient updates on batches drawn from it (none until it
holds `learning_starts` steps). Checkpoints (`model_<i>.pt`, after iteration i), metrics.csv and
TensorBoard go where PPO's go, so play, eval, export and resume treat all three alike. The replay
buffer is not checkpointed: a resumed run refills `learning_starts` steps before it updates again.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, cast

import torch

from locomotion.algos import ALGORITHMS
from locomotion.algos.common import OffPolicyAlgorithm
from locomotion.algos.replay_buffer import ReplayBuffer
from locomotion.config import OffPolicyConfig
from locomotion.distributed import any_rank, broadcast_modules, init_process_group, ranks
from locomotion.env.env import LocomotionEnv
from locomotion.errors import LearnerDiverged, unknown_name
from locomotion.sim.capture import CapturedStep
from locomotion.sim.device import device_clock
from locomotion.train.checkpoint import CheckpointMeta, restore_state, save_atomic
from locomotion.train.interrupt import Interrupt, Interrupted
from locomotion.train.logger import EpisodeReturns, RunWriter


class Means:
    """Means of logged scalars over an iteration, kept on the device until `result` reads them at once."""

    def __init__(self, device: str):
        self.one = torch.ones((), device=device)
        self.sums: dict[str, torch.Tensor] = {}
        self.counts: dict[str, torch.Tensor] = {}

    def add(self, values: Mapping[str, torch.Tensor], count: torch.Tensor | None = None) -> None:
        """Add each 0-d value as the mean of `count` samples (one by default)."""
        count = self.one if count is None else count
        for key, value in values.items():
            self.sums[key] = self.sums.get(key, 0.0) + value * count
            self.counts[key] = self.counts.get(key, 0.0) + count

    def result(self) -> dict[str, float]:
        """The mean of every key that got samples."""
        if not self.sums:
            return {}
        keys = list(self.sums)
        values = torch.stack([*(self.sums[k] for k in keys), *(self.counts[k] for k in keys)]).tolist()
        sums, counts = values[: len(keys)], values[len(keys) :]  # one device-to-host copy above
        return {k: s / c for k, s, c in zip(keys, sums, counts, strict=True) if c > 0}


class OffPolicyRunner:
    """SAC, TD3 or DDPG on `env`, with what `train` uses of the on-policy runner: `restore` and `learn`.

    Each env step of the collection (explore, env step, store) replays from CUDA graphs, like
    PPO's, and so does each gradient update (batch, critic step, and every `policy_delay`-th the
    actor step and targets) when `update_graph` is on; what they log adds up on the device until the
    iteration ends.
    """

    def __init__(
        self,
        env: LocomotionEnv,
        algo: str,
        run_dir: Path,
        deadline: float | None,
        meta: CheckpointMeta,
        graph: bool = True,
        interrupt: Interrupt | None = None,
    ):
        off_policy = {name: entry for name, entry in ALGORITHMS.items() if entry.loop == "off_policy"}
        if algo not in off_policy:
            raise unknown_name("algorithm", algo, off_policy)
        entry = off_policy[algo]
        self.cfg: OffPolicyConfig = entry.settings(env.cfg)
        self.env, self.name, self.run_dir, self.deadline, self.meta = env, algo, run_dir, deadline, meta
        self.interrupt = interrupt
        self.purge_step: int | None = None
        critic_group = "critic" if "critic" in env.cfg.observations else "policy"
        obs_dims = {g: env.obs[g].shape[1] for g in dict.fromkeys(["policy", critic_group])}
        implementation = cast("type[OffPolicyAlgorithm]", entry.load())
        self.algo = implementation(
            self.cfg, obs_dims, env.num_actions, env.num_envs, critic_group, env.device
        )
        self.buffer = ReplayBuffer(
            self.cfg.buffer_steps,
            env.num_envs,
            obs_dims,
            env.num_actions,
            self.cfg.n_step,
            self.cfg.gamma,
            env.device,
        )
        self.episodes = EpisodeReturns(env.num_envs, env.device)
        self.obs = env.obs.clone()  # the actor's input, written in place every step
        self.reset = torch.ones(env.num_envs, dtype=torch.bool, device=env.device)  # new episodes
        self.collect_step = CapturedStep(self._collect_step, env.device, [env.generator], enabled=graph)
        # one recording per kind of update, with the actor step or without (NCCL's collectives inside
        # a capture are untested here: updates across GPUs stay eager)
        replay_updates = graph and self.cfg.update_graph and not ranks().distributed
        self.update_steps = {
            with_actor: CapturedStep(
                functools.partial(self._update_step, with_actor),
                env.device,
                enabled=replay_updates,
                remedy=f"start the run with --set algo.{algo}.update_graph=false, or run it with --eager",
            )
            for with_actor in (False, True)
        }
        init_process_group(env.device)
        self.current_learning_iteration = 0
        self._last_print = -math.inf
        self.writer: RunWriter | None = None  # rank 0's, while it learns

    def _collect_step(self) -> None:
        """Explore from `obs`, step every env and store the transition."""
        actions = self.algo.explore(self.obs, self.reset)
        result = self.env.step(actions)
        self.buffer.write(self.obs, actions, result.reward, result.terminated, result.truncated)
        done = result.terminated | result.truncated
        self.episodes.step(result.reward, done)
        self.obs.update_(result.obs)
        self.reset.copy_(done)

    def _update_step(self, with_actor: bool) -> dict[str, torch.Tensor]:
        """Draw a batch and take one update's steps (`OffPolicyAlgorithm.update_step`)."""
        return self.algo.update_step(self.buffer.sample(self.cfg.batch_size), with_actor)

    def restore(self, checkpoint: dict[str, Any], path: Path) -> None:
        """Continue after the checkpoint's iteration with its networks, targets, optimizers,
        temperature and normalizers."""
        self.current_learning_iteration = restore_state(
            checkpoint, path, self.name, self.algo.load_state_dict
        )

    def purge_logs_from(self, iteration: int) -> None:
        """A resumed run's TensorBoard hides the events a killed run logged at `iteration` and after."""
        self.purge_step = iteration

    def save(self, iteration: int) -> None:
        checkpoint = self.algo.state_dict() | {
            "iter": iteration,
            "meta": self.meta,
            "curricula": self.env.curriculum_state(),
        }
        path = self.run_dir / f"model_{iteration}.pt"
        save_atomic(checkpoint, path)
        if self.writer is not None:
            self.writer.save_model(str(path), iteration)

    def learn(self, iterations: int, init_at_random_ep_len: bool = False) -> None:
        """Run `iterations` iterations, or until the deadline; checkpoint every `save_interval`
        iterations, after the last and after the one a signal interrupted (then raising `Interrupted`).
        A non-finite loss raises `LearnerDiverged` before any save."""
        env = self.env
        if init_at_random_ep_len:  # spreads the time limits out, as rsl_rl's runner does for PPO
            env.episode_length.copy_(torch.randint_like(env.episode_length, env.max_episode_steps))
        broadcast_modules(self.algo.checkpointed_modules())  # every rank starts from rank 0's networks
        main = ranks().is_main  # only rank 0 logs and checkpoints
        self.writer = writer = RunWriter(str(self.run_dir), self.purge_step) if main else None
        self.obs.update_(env.obs)  # a resume reset the envs
        self.reset.fill_(True)  # every episode is new
        first, last = self.current_learning_iteration, self.current_learning_iteration + iterations - 1
        try:
            for it in range(first, last + 1):
                scalars = self._iteration(it, writer)
                out_of_time = any_rank(
                    self.deadline is not None and time.monotonic() >= self.deadline, env.device
                )
                stop = self.interrupt
                interrupted = stop is not None and any_rank(stop.requested, env.device)
                if main and (it % self.cfg.save_interval == 0 or it == last or out_of_time or interrupted):
                    self.save(it)
                if main:
                    self._progress(it, first, last, scalars)
                if interrupted:
                    raise Interrupted(it, (stop and stop.signum) or Interrupt.DEFAULT)
                if out_of_time:
                    break
        finally:
            if writer is not None:
                writer.stop()
            self.writer = None

    def _iteration(self, it: int, writer: RunWriter | None) -> dict[str, float]:
        """Collect, then update, then log iteration `it`; returns the scalars logged."""
        env, cfg, algo = self.env, self.cfg, self.algo
        logs = Means(env.device)
        start = device_clock(env.device)
        with torch.no_grad():  # not inference_mode: the stored tensors feed the gradient updates
            for _ in range(cfg.steps_per_iteration):
                # outside the graph: across GPUs, the normalizers' statistics are all-reduced
                algo.observe(self.obs)
                self.collect_step()
                self.buffer.steps += 1  # the step `write` stored: counted here, outside the graph
        collected = device_clock(env.device)
        learning = self.buffer.size >= cfg.learning_starts
        updates = cfg.steps_per_iteration * cfg.updates_per_step if learning else 0
        for _ in range(updates):
            logs.add(self.update_steps[algo.count_update()]())
        learned = device_clock(env.device)

        scalars = logs.result() | env.read_log() | self.episodes.read()
        bad = {k: v for k, v in scalars.items() if k.startswith("Loss/") and not math.isfinite(v)}
        if bad:
            raise LearnerDiverged(f"the learner diverged at iteration {it}: non-finite losses {bad}")
        scalars |= {
            "Perf/steps_per_s": cfg.steps_per_iteration * env.num_envs / (learned - start),
            "Perf/updates_per_s": updates / (learned - start),
            "Perf/collection_time": collected - start,
            "Perf/learning_time": learned - collected,
        }
        if writer is not None:
            for tag, value in scalars.items():
                writer.add_scalar(tag, value, it)
            writer.end_iteration()
        return scalars

    def _progress(self, it: int, first: int, last: int, scalars: dict[str, float]) -> None:
        """One line every 10 s, and after the first and the last iteration."""
        now = time.monotonic()
        if now - self._last_print < 10 and it not in (first, last):
            return
        self._last_print = now
        position = f"it {it}" if self.deadline is not None else f"it {it + 1}/{last + 1}"
        steps, updates = scalars["Perf/steps_per_s"], scalars["Perf/updates_per_s"]
        reward = f"{scalars['Train/mean_reward']:8.2f}" if "Train/mean_reward" in scalars else "       -"
        print(
            f"[{self.env.cfg.name} {self.name}] {position}  {steps / 1000:7.1f}k steps/s  "
            f"{updates:6.0f} updates/s  reward {reward}",
            flush=True,
        )
