"""What play, eval, export and `train --resume` are pointed at: a task, a run directory or a checkpoint.

A run directory carries its task (`config.json`, the resolved config), so a run of a task file of the
user's own needs no task file again:

  play/eval TASK [--checkpoint C]   a bundled task name or task .toml; C, else the task's bundled policy
  play/eval RUN_DIR                 the run's config.json and newest checkpoint (or --checkpoint)
  play/eval RUN_DIR/model_<i>.pt    that checkpoint, with its run's config.json
  export RUN_DIR | CHECKPOINT       the newest checkpoint of the run, or that one
  train --resume RUN_DIR | RUN_DIR/model_<i>.pt   the run (from its newest checkpoint)
"""

from __future__ import annotations

import shlex
from pathlib import Path

from locomotion.checked_dataclasses import to_dict
from locomotion.config import TaskConfig, bundled_tasks, config_from_dict, load_task, read_config
from locomotion.errors import UserInputError, unknown_name
from locomotion.policy import bundled_policy
from locomotion.train.checkpoint import checkpoints, latest_checkpoint, load_checkpoint

CONFIG = "config.json"


def task_and_checkpoint(
    target: str, checkpoint: Path | None, overrides: tuple[str, ...] = ()
) -> tuple[TaskConfig, Path]:
    """The task to build envs for and the checkpoint to load, from play's and eval's TARGET and
    --checkpoint. The checkpoint is opened once here, so that a bad one fails before any env is built."""
    path = Path(target)
    if path.suffix == ".pt":
        if checkpoint is not None:
            raise UserInputError(f"{target} is a checkpoint already; drop --checkpoint {checkpoint}")
        meta = load_checkpoint(path)["meta"]
        if (path.parent / CONFIG).is_file():
            return read_config(path.parent / CONFIG, overrides), path
        return config_from_dict(to_dict(meta.task), overrides), path  # a checkpoint on its own
    task = task_of(target, overrides)
    if path.is_dir():
        chosen = checkpoint or latest_checkpoint(path)
    else:
        chosen = checkpoint or bundled_policy(task.name)
    load_checkpoint(chosen)
    return task, chosen


def task_of(target: str, overrides: tuple[str, ...] = ()) -> TaskConfig:
    """The task of a TARGET that is a bundled task name, a task .toml or a run directory."""
    path = Path(target)
    if path.is_dir():
        if not (path / CONFIG).is_file():
            raise UserInputError(
                f"{path} is not a run directory (no {CONFIG}); give a task or a run directory"
            )
        return read_config(path / CONFIG, overrides)
    if path.suffix != ".toml" and target not in bundled_tasks():
        error = unknown_name("task", target, bundled_tasks())
        raise UserInputError(f"{error} (or give a task .toml path, a run directory or a checkpoint)")
    return load_task(target, overrides)


def export_checkpoint(target: Path) -> Path:
    """export's CHECKPOINT: a checkpoint, or a run directory's newest."""
    return latest_checkpoint(target) if target.is_dir() else target


def resumed_run(target: Path) -> Path:
    """The run directory that `train --resume TARGET` continues: TARGET, or the run holding the
    checkpoint TARGET, which must be the run's newest (a resume goes on from there)."""
    if target.suffix != ".pt":
        return target
    run_dir = target.parent
    if not (run_dir / CONFIG).is_file():
        raise UserInputError(f"--resume {target}: its folder is not a run directory (no {CONFIG})")
    newest = checkpoints(run_dir)
    if not target.is_file():
        raise UserInputError(f"--resume {target}: no such checkpoint")
    if newest and newest[0].name != target.name:
        raise UserInputError(
            f"--resume {target}: a run resumes from its newest checkpoint, {newest[0].name}; "
            f"give --resume {run_dir}"
        )
    return run_dir


def command(*words: str | Path) -> str:
    """A command line to print, its paths quoted where a shell needs it."""
    return " ".join(shlex.quote(str(w)) for w in words)
