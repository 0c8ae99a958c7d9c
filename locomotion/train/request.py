"""`TrainRequest` apart from the runner: the CLI builds one before the runner's imports load Warp."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from locomotion.algos import DEFAULT_ALGORITHM
from locomotion.config import TaskConfig
from locomotion.train.wandb_sink import LoggerSettings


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
    algo: str = DEFAULT_ALGORITHM  # a name in locomotion.algos.ALGORITHMS
    graph: bool = True  # replay policy steps (and PPO's update steps) from CUDA graphs; False: eager
    log_git_diff: bool = False  # rsl_rl's git/<repo>.diff of the code's repositories (PPO)
    logging: LoggerSettings = field(default_factory=LoggerSettings)  # TensorBoard or W&B, beside metrics.csv
