"""A new run directory: made only once the run can start, and gone again if it fails before its first
checkpoint, so that a failed start never leaves a folder that neither `train` nor `--resume` accepts."""

from __future__ import annotations

import contextlib
import shutil
from collections.abc import Iterator
from pathlib import Path


def has_checkpoint(run_dir: Path) -> bool:
    return any(run_dir.glob("model_*.pt"))


@contextlib.contextmanager
def new_run_dir(path: Path) -> Iterator[Path]:
    """Make `path` (parents too) for a new run. If the body raises before a checkpoint is in it,
    remove what was made: the folder, or, where the folder existed already, the entries added to it."""
    existed = path.is_dir()
    before = set(path.iterdir()) if existed else set()
    path.mkdir(parents=True, exist_ok=True)
    try:
        yield path
    except BaseException:
        if not has_checkpoint(path):
            if not existed:
                shutil.rmtree(path, ignore_errors=True)
            else:
                for entry in set(path.iterdir()) - before:
                    if entry.is_dir() and not entry.is_symlink():
                        shutil.rmtree(entry, ignore_errors=True)
                    else:
                        entry.unlink(missing_ok=True)
        raise
