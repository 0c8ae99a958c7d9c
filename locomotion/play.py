"""`play`: run a policy headless for a number of steps, report its tracking and optionally record
the rollout."""

from __future__ import annotations

from pathlib import Path

from locomotion.config import TaskConfig, for_play
from locomotion.env.env import LocomotionEnv
from locomotion.evaluate import TrackingMetrics, run_policy
from locomotion.rollout import Recorder, Rollout


def play(
    task: TaskConfig,
    checkpoint: Path | str,
    num_envs: int,
    steps: int,
    device: str | None,
    record: bool = False,
    graph: bool = True,
) -> tuple[dict[str, float], Rollout | None]:
    """The tracking metrics of `steps` steps of the checkpoint's policy (or a `NO_NETWORK` one), and
    the rollout when `record` is on."""
    env = LocomotionEnv(for_play(task), num_envs, device=device, seed=0)
    # errors count after a 1 s warm-up, or after half of a shorter run, so that some steps count
    metrics = TrackingMetrics(env, warmup_steps=min(round(1.0 / env.step_dt), steps // 2))
    recorder = Recorder(env, str(checkpoint)) if record else None
    run_policy(env, checkpoint, steps, metrics, recorder, graph=graph)
    return metrics.summary(), recorder.rollout() if recorder is not None else None
