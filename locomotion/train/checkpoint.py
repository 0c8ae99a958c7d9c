"""Checkpoints: written atomically, read with `weights_only=True` so a file can never run code."""

from __future__ import annotations

import json
import re
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from locomotion.algos import ALGORITHMS
from locomotion.checked_dataclasses import to_dict
from locomotion.config import TaskConfig, config_from_dict
from locomotion.deploy import SCHEMA_2_SAFETY, DeployError, PolicySpec, spec_from_dict, spec_json
from locomotion.errors import UserInputError, first_line
from locomotion.files import write_atomic
from locomotion.policy_spec import flat_ground_spec

if TYPE_CHECKING:
    from locomotion.env.env import LocomotionEnv

# 1: the task and observation layout as JSON text, and no policy spec. 2 keeps a policy.json of
# deploy.SCHEMA_VERSION 2, 3 of schema 3 (the safety filter's braking time and one-way coast): a new
# schema version is a new format here, with an upgrade from the one before.
CHECKPOINT_FORMAT = 3
_NAME = re.compile(r"model_(\d+)\.pt")


def save_atomic(obj: dict[str, Any], path: Path) -> None:
    """torch.save to a temporary file in the same folder, then rename: a kill leaves old or new. A
    `CheckpointMeta` under "meta" (as `load_checkpoint` gives it) is saved as its plain data."""
    if isinstance(obj.get("meta"), CheckpointMeta):
        obj = obj | {"meta": obj["meta"].to_dict()}
    write_atomic(path, lambda f: torch.save(obj, f))


def remove_partial_saves(run_dir: Path) -> None:
    """Delete the temporary files of writes that a kill cut short (never a checkpoint)."""
    for tmp in run_dir.glob(".*.tmp"):
        tmp.unlink(missing_ok=True)


def load_checkpoint(path: str | Path, map_location: str = "cpu") -> dict[str, Any]:
    """Load a checkpoint safely, its "meta" a checked `CheckpointMeta`; a missing, corrupt or foreign
    file is one clear error."""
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
    checkpoint["meta"] = CheckpointMeta.from_dict(checkpoint["meta"], str(path))
    return checkpoint


def restore_state(
    checkpoint: dict[str, Any], path: Path, algo: str, load: Callable[[dict[str, Any]], object]
) -> int:
    """Load a checkpoint of `algo` (read from `path`) through `load`; the iteration to go on at."""
    if checkpoint["meta"].algo != algo:
        raise UserInputError(f"{path} holds a {checkpoint['meta'].algo!r} policy, not {algo.upper()}")
    try:
        load(checkpoint)
    except (RuntimeError, KeyError, ValueError) as e:  # missing, unexpected or misshapen state
        raise UserInputError(f"Checkpoint {path} does not fit this task: {first_line(e)}") from None
    return int(checkpoint["iter"]) + 1


def _is_exported(path: Path) -> bool:
    """A zip archive of an exported program: torch.export's holds `<name>/archive_format`, an older
    TorchScript export `<name>/code/`; torch.save's holds neither."""
    if not zipfile.is_zipfile(path):
        return False
    with zipfile.ZipFile(path) as archive:
        return any(name.endswith("/archive_format") or "/code/" in name for name in archive.namelist())


def checkpoints(run_dir: Path) -> list[Path]:
    """The checkpoints `model_<i>.pt` in `run_dir`, newest (highest iteration) first."""
    found = [p for p in run_dir.glob("model_*.pt") if _NAME.fullmatch(p.name)]
    return sorted(found, key=iteration_of, reverse=True)


def iteration_of(checkpoint: Path) -> int:
    """i of `model_<i>.pt`."""
    match = _NAME.fullmatch(checkpoint.name)
    assert match, f"not a checkpoint's name: {checkpoint.name}"
    return int(match.group(1))


def latest_checkpoint(run_dir: Path) -> Path:
    """The checkpoint with the highest iteration in `run_dir`."""
    found = checkpoints(run_dir)
    if not found:
        raise UserInputError(f"No checkpoint (model_<iteration>.pt) in {run_dir}")
    return found[0]


def newest_readable_checkpoint(
    run_dir: Path, map_location: str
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


@dataclass(frozen=True)
class CheckpointMeta:
    """What play, eval and export read of a checkpoint, without the training code: the resolved task it
    trained on, each observation group's input width, and the deployable spec of its policy (what
    `export` writes as policy.json, and what play and eval check an env against). A checkpoint holds
    it as plain data (`to_dict`); `load_checkpoint` reads it back with `from_dict`, which checks it."""

    task: TaskConfig
    obs_sizes: dict[str, int]  # group -> the width of its input, history frames included
    spec: PolicySpec

    @property
    def algo(self) -> str:
        return self.spec.algo

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": CHECKPOINT_FORMAT,
            "task": to_dict(self.task),
            "obs_sizes": dict(self.obs_sizes),
            "spec": json.loads(spec_json(self.spec)),
        }

    @classmethod
    def from_dict(cls, raw: Any, where: str) -> CheckpointMeta:
        """The meta a checkpoint holds, checked; one UserInputError naming `where` if it is not one."""
        found = raw.get("format") if isinstance(raw, dict) else None
        if found not in (1, 2, CHECKPOINT_FORMAT):
            raise UserInputError(
                f"{where} is a checkpoint of format {found!r}; this locomotion reads "
                f"{CHECKPOINT_FORMAT}, 2 and 1"
            )
        if found == 1 and "algo" in raw:
            _check_algo(raw["algo"], where)
        try:
            meta = (
                _from_format_1(raw)
                if found == 1
                else cls._decode(_from_format_2(raw) if found == 2 else raw, where)
            )
        except (KeyError, ValueError) as e:  # a missing key, bad JSON, a field of the wrong type
            raise UserInputError(f"{where} holds no readable locomotion meta: {e}") from None
        if found == 1:
            _check_robot_unchanged(raw, meta)
        _check_algo(meta.algo, where)
        return meta

    @classmethod
    def _decode(cls, raw: dict[str, Any], where: str) -> CheckpointMeta:
        sizes = raw["obs_sizes"]
        if not isinstance(sizes, dict) or not all(isinstance(v, int) for v in sizes.values()):
            raise DeployError(f"obs_sizes: expected group widths, got {sizes!r}")
        return cls(config_from_dict(raw["task"]), sizes, spec_from_dict(raw["spec"], where))


def _check_algo(algo: str, where: str) -> None:
    if algo not in ALGORITHMS:
        raise UserInputError(
            f"Unknown policy type {algo!r} in checkpoint {where}. Valid types are: {list(ALGORITHMS)}"
        )


def _from_format_1(raw: dict[str, Any]) -> CheckpointMeta:
    """Format 1 kept the task and the observation layout as JSON text and no spec: the spec is made
    from the robot's files as they are now."""
    task = config_from_dict(json.loads(raw["config"]))
    layout, history = json.loads(raw["obs_layout"]), json.loads(raw["obs_history"])
    sizes = {group: history[group] * sum(t["size"] for t in terms) for group, terms in layout.items()}
    policy_terms = [(t["name"], t["size"]) for t in layout["policy"]]
    return CheckpointMeta(task, sizes, flat_ground_spec(task, policy_terms, raw["algo"]))


def _from_format_2(raw: dict[str, Any]) -> dict[str, Any]:
    """Format 2's safety filter had no braking distance and no one-way coast: its task gets schema 2's
    filter, as its spec does (`spec_from_dict` reads schema 2 so)."""
    task = raw["task"]
    if not isinstance(task, dict) or not isinstance(task.get("safety", {}), dict):
        return raw  # decoding names what is wrong
    return raw | {"task": task | {"safety": SCHEMA_2_SAFETY | task.get("safety", {})}}


def _check_robot_unchanged(raw: dict[str, Any], meta: CheckpointMeta) -> None:
    """A format-1 spec comes from the robot's files as they are now: they must still have the joints,
    default pose and action scale that the policy trained with."""
    spec = meta.spec
    trained = (raw.get("joint_names"), raw.get("default_joint_pos"), raw.get("action_scale"))
    now = ([j.name for j in spec.joints], [j.default_pos for j in spec.joints], spec.actions.scale)
    if trained != now:
        raise UserInputError(
            f"The checkpoint's robot {meta.task.robot!r} has changed since training: joints, default pose "
            f"or action scale {trained} then, {now} now"
        )


def checkpoint_meta(env: LocomotionEnv, algo: str) -> CheckpointMeta:
    """The meta of `env`'s policy trained with `algo`."""
    terms = [(s.name, s.size) for s in env.observations.layout["policy"]]
    sizes = {group: int(env.obs[group].shape[1]) for group in env.cfg.observations}
    return CheckpointMeta(env.cfg, sizes, flat_ground_spec(env.cfg, terms, algo))
