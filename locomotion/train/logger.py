"""Training logs: a CSV of every scalar plus TensorBoard or W&B, and a one-line progress display."""

from __future__ import annotations

import csv
import json
import math
import sys
import time
from pathlib import Path

import torch
from rsl_rl.utils.log_writer import LogWriter
from rsl_rl.utils.logger import Logger
from torch.utils.tensorboard import SummaryWriter

from locomotion.distributed import any_rank
from locomotion.errors import LearnerDiverged
from locomotion.files import write_text_atomic
from locomotion.train.interrupt import Interrupt, Interrupted
from locomotion.train.wandb_sink import LoggerSettings, WandbSink

# Long format: iteration, wall_time_s, tag, value. wall_time_s counts training time; a resumed run's
# clock goes on from its last row, so the downtime between a kill and the resume is left out.
METRICS_CSV = "metrics.csv"


class BudgetReached(Exception):
    """The `--minutes` budget ran out after iteration `iteration`."""

    def __init__(self, iteration: int):
        super().__init__(f"the time budget ran out after iteration {iteration}")
        self.iteration = iteration


class RunWriter(LogWriter):
    """rsl_rl's log writer: every scalar goes to `metrics.csv` and to TensorBoard or W&B, as the
    run's run.json says (`train --logger`, `locomotion/train/wandb_sink.py`).

    A resumed run passes `purge_step`, the iteration it resumes at: TensorBoard then hides the
    events of that step and later ones which a killed run had logged (`truncate_metrics` drops
    them from metrics.csv), so the curves do not overlap. W&B steps only go forward: a W&B run keeps
    what the killed run logged after its last checkpoint."""

    def __init__(self, log_dir: str, purge_step: int | None = None):
        run_dir = Path(log_dir)
        path = run_dir / METRICS_CSV
        self._start = time.monotonic() - _logged_seconds(path)
        settings = logger_settings(run_dir)
        self._sink: SummaryWriter | WandbSink
        if settings.logger == "wandb":
            self._sink = WandbSink(run_dir, settings)
        else:
            self._sink = SummaryWriter(log_dir=log_dir, purge_step=purge_step)  # flushed each iteration
        self._file = open(path, "a", newline="")  # noqa: SIM115  (open for the run)
        self._csv = csv.writer(self._file)
        if self._file.tell() == 0:
            self._csv.writerow(["iteration", "wall_time_s", "tag", "value"])

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        if not tag.endswith("/time"):  # rsl_rl's wall-clock-indexed copies; the CSV has wall_time_s
            elapsed = time.monotonic() - self._start
            self._csv.writerow([global_step, f"{elapsed:.3f}", tag, f"{float(scalar_value):.6g}"])
            self._sink.add_scalar(tag, scalar_value, global_step)

    def end_iteration(self) -> None:
        """Flush both, so that a kill loses no iteration that a checkpoint holds."""
        self._file.flush()
        self._sink.flush()

    def save_model(self, model_path: str, it: int) -> None:
        """A checkpoint was written: W&B uploads it when the run asked for that."""
        if isinstance(self._sink, WandbSink):
            self._sink.save_checkpoint(Path(model_path), it)

    def stop(self) -> None:
        self._sink.close()
        self._file.close()


def logger_settings(run_dir: Path) -> LoggerSettings:
    """The run's logging, from its run.json (TensorBoard for runs made before there was a choice)."""
    path = run_dir / "run.json"
    return LoggerSettings(**json.loads(path.read_text()).get("logging", {}) if path.exists() else {})


def _logged_seconds(path: Path) -> float:
    """The last wall_time_s of a metrics.csv, or 0 when there is none yet."""
    if not path.exists():
        return 0.0
    with open(path, newline="") as f:
        return max((float(row["wall_time_s"]) for row in csv.DictReader(f)), default=0.0)


def read_metrics(run_dir: Path) -> dict[str, list[tuple[int, float, float]]]:
    """tag -> [(iteration, wall_time_s, value), ...] from a run's metrics.csv."""
    series: dict[str, list[tuple[int, float, float]]] = {}
    with open(run_dir / METRICS_CSV, newline="") as f:
        for row in csv.DictReader(f):
            series.setdefault(row["tag"], []).append(
                (int(row["iteration"]), float(row["wall_time_s"]), float(row["value"]))
            )
    return series


def truncate_metrics(run_dir: Path, last_iteration: int) -> None:
    """Drop rows after `last_iteration` (logged after the checkpoint a resume starts from) and any
    partial last line left by a kill. The file is replaced whole: a kill now leaves the old rows or
    the new ones, never a truncated file."""
    path = run_dir / METRICS_CSV
    if not path.exists():
        return
    lines = path.read_text().splitlines(keepends=True)
    kept = [lines[0]] if lines else []
    for line in lines[1:]:
        if not line.endswith("\n"):
            break
        if int(line.split(",", 1)[0]) <= last_iteration:
            kept.append(line)
    write_text_atomic(path, "".join(kept))


class EpisodeReturns:
    """Every env's return and length so far in its episode and, summed on the device until `read()`,
    the returns and lengths of the episodes that ended and the mean reward of each step."""

    def __init__(self, num_envs: int, device: str):
        self.returns = torch.zeros(num_envs, device=device)
        self.lengths = torch.zeros(num_envs, device=device)
        self._sums = torch.zeros(5, device=device)  # ended returns, ended lengths, ended, step rewards, steps

    def step(self, rewards: torch.Tensor, done: torch.Tensor) -> None:
        """Add one step's rewards [N]; `done` [N] ends episodes."""
        self.returns += rewards
        self.lengths += 1
        ended = done.float()
        one = ended.new_ones(())
        self._sums += torch.stack(
            [(self.returns * ended).sum(), (self.lengths * ended).sum(), ended.sum(), rewards.mean(), one]
        )
        self.returns.masked_fill_(done, 0.0)
        self.lengths.masked_fill_(done, 0.0)

    def read(self) -> dict[str, float]:
        """`Train/mean_step_reward`, and `Train/mean_reward` and `Train/mean_episode_length` over the
        episodes that ended (absent when none did), since the last call: one host copy."""
        returns, lengths, ended, step_rewards, steps = self._sums.tolist()
        self._sums.zero_()
        means = {"Train/mean_step_reward": step_rewards / steps} if steps else {}
        if ended:
            means |= {"Train/mean_reward": returns / ended, "Train/mean_episode_length": lengths / ended}
        return means


class ProgressLogger(Logger):
    """rsl_rl's logger set-up (writer, code state), with our own per-iteration `log`: one progress
    line instead of rsl_rl's block, scalars that were summed on the device during the iteration,
    a stop on a diverged learner, `BudgetReached` when time is up and `Interrupted` after a signal.

    rsl_rl's code state (`git/<repo>.diff`: the commit, status and uncommitted diff of each
    repository it finds above rsl_rl's and our package) is written only with `log_git_diff`: a run
    directory is often shared, and the diff holds whatever else was being worked on."""

    def __init__(
        self,
        *,
        task_name: str,
        deadline: float | None,
        interrupt: Interrupt | None,
        log_git_diff: bool,
        **kwargs,
    ):
        super().__init__(**kwargs)
        self.task_name = task_name
        self.deadline = deadline  # time.monotonic() at which to stop, or None
        self.interrupt = interrupt
        self.log_git_diff = log_git_diff
        self._interactive = sys.stdout.isatty()
        self._last_print = 0.0
        self._mean_reward: float | None = None

    def log(  # type: ignore[override]  # our runner passes the iteration's scalars instead of rsl_rl's buffers
        self,
        it: int,
        start_it: int,
        total_it: int,
        collect_time: float,
        learn_time: float,
        loss_dict: dict,
        learning_rate: float,
        action_std: torch.Tensor,
        scalars: dict[str, float],
    ) -> None:
        bad = {k: v for k, v in loss_dict.items() if not math.isfinite(v)}
        if bad:
            raise LearnerDiverged(f"the learner diverged at iteration {it}: non-finite losses {bad}")
        steps = self.cfg["num_steps_per_env"] * self.num_envs * self.gpu_world_size
        self.tot_timesteps += steps
        self.tot_time += collect_time + learn_time
        self._mean_reward = scalars.get("Train/mean_reward", self._mean_reward)
        if self.writer is not None:  # rank 0 alone writes
            scalars = (
                scalars
                | {f"Loss/{key}": value for key, value in loss_dict.items()}
                | {
                    "Loss/learning_rate": learning_rate,
                    "Policy/mean_std": action_std.mean().item(),
                    "Perf/total_fps": int(steps / (collect_time + learn_time)),
                    "Perf/collection_time": collect_time,
                    "Perf/learning_time": learn_time,
                    "Perf/steps_per_s": steps / (collect_time + learn_time),
                    "Perf/collection_steps_per_s": steps / collect_time,
                }
            )
            for tag, value in scalars.items():
                self.writer.add_scalar(tag, value, it)
            self.writer.end_iteration()
            self._print_progress(it, start_it, total_it, steps / (collect_time + learn_time))
        if self.interrupt is not None and any_rank(self.interrupt.requested, self.device):
            raise Interrupted(it, self.interrupt.signum or Interrupt.DEFAULT)
        if any_rank(self.deadline is not None and time.monotonic() >= self.deadline, self.device):
            raise BudgetReached(it)

    def _store_code_state(self) -> list[str]:
        return super()._store_code_state() if self.log_git_diff else []

    def _print_progress(self, it: int, start_it: int, total_it: int, steps_per_s: float) -> None:
        done = it + 1 - start_it
        if self.deadline is not None:
            remaining = max(0.0, self.deadline - time.monotonic())
            fraction = self.tot_time / (self.tot_time + remaining) if self.tot_time + remaining else 1.0
            position = f"it {it}"
        else:
            remaining = self.tot_time / done * (total_it - start_it - done)
            fraction = done / (total_it - start_it)
            position = f"it {it + 1}/{total_it}"
        bar = "#" * round(20 * fraction) + "." * (20 - round(20 * fraction))
        reward = f"{self._mean_reward:8.2f}" if self._mean_reward is not None else "       -"
        minutes, seconds = divmod(int(remaining), 60)
        line = (
            f"[{self.task_name}] {position} |{bar}| {steps_per_s / 1000:7.1f}k steps/s  "
            f"reward {reward}  ETA {minutes}:{seconds:02d}"
        )
        now = time.monotonic()
        if self._interactive:
            print("\r" + line, end="", flush=True)
        elif now - self._last_print >= 10 or done == 1 or it + 1 == total_it:
            print(line, flush=True)
            self._last_print = now
