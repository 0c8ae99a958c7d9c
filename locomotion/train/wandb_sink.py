"""Where a run's scalars go besides metrics.csv (`train --logger`), and its Weights & Biases sink.

W&B is an optional extra (`pip install 'locomotion[wandb]'`): imported only by a run that logs to
it. A W&B run gets the scalars of metrics.csv (one W&B step per iteration), the run directory's
config.json and run.json as its config and, with `--wandb-checkpoints`, each checkpoint as a
`model` artifact. `WANDB_MODE=offline` keeps it all in `RUN_DIR/wandb/` for `wandb sync`.
"""

from __future__ import annotations

import importlib.util
import json
import secrets
import string
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from locomotion.errors import UserInputError, first_line

LOGGERS = ("tensorboard", "wandb")


@dataclass(frozen=True)
class LoggerSettings:
    """How a run logs, kept in its run.json so that a resume logs the same way (to the same W&B run)."""

    logger: Literal["tensorboard", "wandb"] = "tensorboard"
    wandb_project: str = "locomotion"
    wandb_entity: str | None = None  # None: the W&B account's default entity
    wandb_checkpoints: bool = False  # upload every checkpoint as an artifact
    wandb_id: str | None = None  # the W&B run's id, drawn when the run starts

    def __post_init__(self) -> None:
        if self.logger == "wandb" and importlib.util.find_spec("wandb") is None:
            raise UserInputError("--logger wandb needs the wandb package: pip install 'locomotion[wandb]'")


def new_wandb_id() -> str:
    """8 random lowercase letters and digits, as W&B draws its run ids."""
    return "".join(secrets.choice(string.ascii_lowercase + string.digits) for _ in range(8))


class WandbSink:
    """A W&B run, written to like TensorBoard's SummaryWriter (`add_scalar`, `flush`, `close`):
    scalars are gathered until `flush` and logged together at their iteration."""

    def __init__(self, run_dir: Path, settings: LoggerSettings):
        import wandb

        config = {name: json.loads((run_dir / f"{name}.json").read_text()) for name in ("config", "run")}
        try:
            self._run = wandb.init(
                project=settings.wandb_project,
                entity=settings.wandb_entity,
                id=settings.wandb_id,
                name=run_dir.name,
                group=config["config"]["name"],
                dir=run_dir,
                config=config,
                resume="allow",  # a resumed run goes on in the same W&B run
                settings=wandb.Settings(silent=True, console="off"),
            )
        except wandb.errors.Error as e:
            raise UserInputError(
                f"W&B did not start: {first_line(e)} (run `wandb login`, or set WANDB_MODE=offline)"
            ) from None
        self._wandb = wandb
        self._checkpoints = settings.wandb_checkpoints
        self._pending: dict[str, float] = {}
        self._step = 0
        where = "offline, in " + str(Path(self._run.dir).parent) if self._run.offline else self._run.url
        print(f"W&B run {self._run.id} ({where})")

    def add_scalar(self, tag: str, value: float, step: int) -> None:
        self._pending[tag] = float(value)
        self._step = step

    def flush(self) -> None:
        if self._pending:
            self._run.log(self._pending, step=self._step)
            self._pending = {}

    def save_checkpoint(self, path: Path, iteration: int) -> None:
        """Upload `path` as a version of the run's `model` artifact, when the run asked for it."""
        if self._checkpoints:
            artifact = self._wandb.Artifact(f"{self._run.id}-model", type="model")
            artifact.add_file(str(path))
            self._run.log_artifact(artifact, aliases=["latest", f"iteration_{iteration}"])

    def close(self) -> None:
        self.flush()
        self._run.finish()
