"""Rollout files: a recorded gait that the viewer replays, in one `.npz` (no pickles).

Arrays (T steps, R robots, B bodies, K reward terms, F feet):
  format            "locomotion-rollout"      version      1
  scene_xml         the scene's MJCF text      policy_dt    seconds per step
  task, checkpoint  where the gait came from
  qpos              [T, R, nq] float32         commands     [T, R, 3] (vx, vy, yaw rate)
  body_pos          [T, R, B, 3] world m       body_quat    [T, R, B, 4] world (w, x, y, z)
  base_lin_vel      [T, R, 3] base frame       base_ang_vel [T, R, 3]
  reward_names      [K] str                    rewards      [T, R, K] weighted, per step
  foot_names        [F] str                    foot_contact [T, R, F] bool
  terrain_heights   [rows, cols] float32 m     terrain_grid (x₀, y₀, resolution) m: sample [i, j] at
                                                 (x₀ + j·res, y₀ + i·res); both empty on flat ground

Body poses are the simulator's own (xpos, xquat): MuJoCo computes the same ones from `qpos` and
`scene_xml` (`compile_xml` restores the heightfield), and the viewer draws geoms from them without
running kinematics.
"""

from __future__ import annotations

import zipfile
import zlib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch

from locomotion.env.env import LocomotionEnv, StepResult
from locomotion.errors import UserInputError

FORMAT = "locomotion-rollout"
VERSION = 1


@dataclass(frozen=True)
class Frame:
    """One policy step of R robots: what the viewer draws and plots, and a rollout file keeps per step."""

    qpos: np.ndarray  # [R, nq]
    body_pos: np.ndarray  # [R, B, 3] world
    body_quat: np.ndarray  # [R, B, 4] world, w x y z
    commands: np.ndarray  # [R, 3] vx, vy, yaw rate
    base_lin_vel: np.ndarray  # [R, 3] base frame
    base_ang_vel: np.ndarray  # [R, 3] base frame
    rewards: np.ndarray  # [R, K] weighted
    foot_contact: np.ndarray  # [R, F] bool


STEP_ARRAYS = tuple(f.name for f in fields(Frame))


def env_frame(env: LocomotionEnv) -> Frame:
    """The current step of every env (after `step()` or `reset()`), copied to host arrays."""
    return Frame(
        qpos=_np(env.sim.qpos),
        body_pos=_np(env.sim.xpos),
        body_quat=_np(env.sim.xquat),
        commands=_np(env.commands.value),
        base_lin_vel=_np(env.state.base_lin_vel),
        base_ang_vel=_np(env.state.base_ang_vel),
        rewards=_np(env.rewards.last),
        foot_contact=_np(env.state.foot_contact),
    )


@dataclass
class Rollout:
    scene_xml: str
    policy_dt: float
    task: str
    checkpoint: str
    reward_names: list[str]
    foot_names: list[str]
    # One array per Frame field, stacked over steps: [T, R, ...].
    qpos: np.ndarray
    body_pos: np.ndarray
    body_quat: np.ndarray
    commands: np.ndarray
    base_lin_vel: np.ndarray
    base_ang_vel: np.ndarray
    rewards: np.ndarray
    foot_contact: np.ndarray
    terrain_heights: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), np.float32))
    terrain_grid: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))

    @property
    def num_steps(self) -> int:
        return self.qpos.shape[0]

    @property
    def num_robots(self) -> int:
        return self.qpos.shape[1]

    def frame(self, step: int) -> Frame:
        return Frame(**{name: getattr(self, name)[step] for name in STEP_ARRAYS})

    def save(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {k: np.asarray(v) for k, v in vars(self).items()}
        header = {"format": np.array(FORMAT), "version": np.array(VERSION)}
        np.savez_compressed(path, **cast(dict[str, Any], header | arrays))

    @classmethod
    def load(cls, path: Path) -> Rollout:
        """Read a rollout file; anything else (a missing, corrupt or foreign file) is one clear error."""
        if Path(path).is_dir():
            raise UserInputError(f"{path} is a directory; give a rollout file (.npz)")
        if not Path(path).is_file():
            raise UserInputError(f"Rollout file not found: {path}")
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error):  # damaged, or pickles
            raise UserInputError(
                f"{path} is not a readable rollout file (corrupt, or not an .npz of plain arrays)"
            ) from None
        if arrays.get("format", np.array("")).item() != FORMAT:
            raise UserInputError(f"{path} is not a locomotion rollout (no format={FORMAT!r})")
        if arrays["version"].item() != VERSION:
            raise UserInputError(
                f"{path} is rollout version {arrays['version'].item()}; this reads {VERSION}"
            )
        names = [f.name for f in fields(cls)]
        missing = [n for n in names if n not in arrays]
        if missing:
            raise UserInputError(f"{path} lacks the arrays {missing}")
        steps = {n: arrays[n].shape[:2] for n in STEP_ARRAYS}
        if len(set(steps.values())) != 1:
            raise UserInputError(f"{path} has per-step arrays of different [steps, robots]: {steps}")
        scalars = {"scene_xml": str, "policy_dt": float, "task": str, "checkpoint": str}
        values = {n: scalars[n](arrays[n].item()) if n in scalars else arrays[n] for n in names}
        values["reward_names"] = [str(s) for s in values["reward_names"]]
        values["foot_names"] = [str(s) for s in values["foot_names"]]
        return cls(**values)


class Recorder:
    """Collects one frame per step from an env, then builds a `Rollout`."""

    def __init__(self, env: LocomotionEnv, checkpoint: str):
        self.env = env
        self.checkpoint = checkpoint
        self._frames: list[Frame] = []

    def add(self, result: StepResult) -> None:
        """Record the step that produced `result` (read from the env, which holds more than `result`)."""
        self._frames.append(env_frame(self.env))

    def __len__(self) -> int:
        return len(self._frames)

    def rollout(self) -> Rollout:
        env = self.env
        heights, grid = env.terrain_record()
        steps = {name: np.stack([getattr(f, name) for f in self._frames]) for name in STEP_ARRAYS}
        return Rollout(
            scene_xml=env.sim.scene.xml,
            policy_dt=env.step_dt,
            task=env.cfg.name,
            checkpoint=self.checkpoint,
            reward_names=list(env.rewards.names),
            foot_names=list(env.sim.scene.robot.feet),
            terrain_heights=heights,
            terrain_grid=grid,
            **steps,
        )


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy().copy()
