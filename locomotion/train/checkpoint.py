"""Checkpoints: written atomically, read with `weights_only=True` so a file can never run code."""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from locomotion.errors import UserInputError
from locomotion.files import write_atomic
from locomotion.checked_dataclasses import to_dict

if TYPE_CHECKING:
    from locomotion.env.env import LocomotionEnv

CHECKPOINT_FORMAT = 1
_NAME = re.compile(r"model_(\d+)\.pt")


def save_atomic(obj: dict[str, Any], path: Path) -> None:
    """torch.save to a temporary file in the same folder, then rename: a kill leaves old or new."""
    write_atomic(path, lambda f: torch.save(obj, f))


def remove_partial_saves(run_dir: Path) -> None:
    """Delete the temporary files of writes that a kill cut short (never a checkpoint)."""
    for tmp in run_dir.glob(".*.tmp"):
        tmp.unlink(missing_ok=True)


def load_checkpoint(path: str | Path, map_location: str = "cpu") -> dict[str, Any]:
    """Load a checkpoint safely; a missing, corrupt or foreign file is one clear error."""
    path = Path(path)
    if path.is_dir():
        raise UserInputError(f"{path} is a directory; give a checkpoint file (model_<iteration>.pt)")
    if not path.is_file():
        raise UserInputError(f"Checkpoint not found: {path}")
    if _is_exported(path):
        raise UserInputError(f"{path} is an exported policy, not a training checkpoint")
    try:
        checkpoint = torch.load(path, map_location=map_location, weights_only=True)
    except Exception:  # unpickling errors come in many types, and torch's texts suggest unsafe loading
        raise UserInputError(
            f"{path} is not a readable checkpoint (corrupt, empty, or holding objects other than "
            "tensors and plain data, which are never unpickled)"
        ) from None
    if not isinstance(checkpoint, dict) or "actor_state_dict" not in checkpoint or "meta" not in checkpoint:
        raise UserInputError(f"{path} is not a locomotion checkpoint (no actor_state_dict or meta)")
    return checkpoint


def _is_exported(path: Path) -> bool:
    """A zip archive of an exported program: torch.export's holds `<name>/archive_format`, an older
    TorchScript export `<name>/code/`; torch.save's holds neither."""
    if not zipfile.is_zipfile(path):
        return False
    with zipfile.ZipFile(path) as archive:
        return any(name.endswith("/archive_format") or "/code/" in name for name in archive.namelist())


def checkpoints(run_dir: Path) -> list[Path]:
    """The checkpoints `model_<i>.pt` in `run_dir`, newest (highest iteration) first."""
    found = [(int(m.group(1)), p) for p in run_dir.glob("model_*.pt") if (m := _NAME.fullmatch(p.name))]
    return [p for _, p in sorted(found, reverse=True)]


def latest_checkpoint(run_dir: Path) -> Path:
    """The checkpoint with the highest iteration in `run_dir`."""
    found = checkpoints(run_dir)
    if not found:
        raise UserInputError(f"No checkpoint (model_<iteration>.pt) in {run_dir}")
    return found[0]


def newest_readable_checkpoint(
    run_dir: Path, map_location: str = "cpu"
) -> tuple[Path, dict[str, Any], list[str]] | None:
    """The newest checkpoint of `run_dir` that loads, with why each newer one was skipped (a kill or
    a full disk can leave a truncated file); None when `run_dir` holds no checkpoint at all."""
    found = checkpoints(run_dir)
    if not found:
        return None
    skipped: list[str] = []
    for path in found:
        try:
            return path, load_checkpoint(path, map_location), skipped
        except UserInputError as e:
            skipped.append(f"Skipped {path.name}: {e}")
    raise UserInputError(f"No readable checkpoint in {run_dir}: {'; '.join(skipped)}")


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
