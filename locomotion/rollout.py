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

A rollout file is shared like a picture, so `load` trusts nothing in it: every array's type and
shape is checked, and the scene must compile to a model that fits them without naming any other
file (`<include>`, or `file=` on a mesh, texture, heightfield, skin or model), which MuJoCo would
otherwise read from the viewer's disk.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ElementTree
import zipfile
import zlib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import mujoco
import numpy as np

from locomotion.errors import UserInputError, first_line
from locomotion.sim.scene import GROUND, compile_xml
from locomotion.sim.sensors import sensor_name

if TYPE_CHECKING:  # replay reads rollouts without building an env: no torch, no Warp
    import torch

    from locomotion.env.env import LocomotionEnv, StepResult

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
# Each per-step array's dims after [steps, robots]: a number, or the name of a size it must share.
STEP_SHAPES: dict[str, tuple[int | str, ...]] = {
    "qpos": ("nq",),
    "body_pos": ("bodies", 3),
    "body_quat": ("bodies", 4),
    "commands": (3,),
    "base_lin_vel": (3,),
    "base_ang_vel": (3,),
    "rewards": ("reward terms",),
    "foot_contact": ("feet",),
}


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
        """Read a rollout file; anything else (a missing, corrupt, foreign or malformed file, or one
        whose scene would read other files) is one clear error."""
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
        format_ = arrays.get("format", np.array(""))
        if format_.shape != () or format_.item() != FORMAT:
            raise UserInputError(f"{path} is not a locomotion rollout (no format={FORMAT!r})")
        version = _scalar(arrays, "version", "iu", path)
        if version != VERSION:
            raise UserInputError(f"{path} is rollout version {version}; this reads {VERSION}")
        names = [f.name for f in fields(cls)]
        missing = [n for n in names if n not in arrays]
        if missing:
            raise UserInputError(f"{path} lacks the arrays {missing}")
        values: dict[str, Any] = {
            n: _scalar(arrays, n, "U", path) for n in ("scene_xml", "task", "checkpoint")
        }
        values["policy_dt"] = float(_scalar(arrays, "policy_dt", "fiu", path))
        if not (math.isfinite(values["policy_dt"]) and values["policy_dt"] > 0):
            raise UserInputError(f"{path}: policy_dt must be a number > 0, got {values['policy_dt']}")
        for n in ("reward_names", "foot_names"):
            if arrays[n].ndim != 1 or arrays[n].dtype.kind != "U":
                raise UserInputError(f"{path}: {n} must be a list of names, got {_described(arrays[n])}")
            values[n] = [str(s) for s in arrays[n]]
        values |= _checked_steps(arrays, path, len(values["reward_names"]), len(values["foot_names"]))
        values |= _checked_terrain(arrays, path)
        rollout = cls(**values)
        _check_scene(rollout, path)
        return rollout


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


def _described(array: np.ndarray) -> str:
    return f"an array of {array.dtype} of shape {array.shape}"


def _scalar(arrays: dict[str, np.ndarray], name: str, kinds: str, path: Path) -> Any:
    """The one value of a 0-d array whose dtype kind is one of `kinds` (U: text; f, i, u: numbers)."""
    array = arrays[name]
    if array.shape != () or array.dtype.kind not in kinds:
        kind = "text" if kinds == "U" else "a number"
        raise UserInputError(f"{path}: {name} must be one value ({kind}), got {_described(array)}")
    return array.item()


def _checked_steps(arrays: dict[str, np.ndarray], path: Path, terms: int, feet: int) -> dict[str, np.ndarray]:
    """The per-step arrays, each [steps, robots, ...] as STEP_SHAPES says, floats finite."""
    steps = {n: arrays[n].shape[:2] for n in STEP_ARRAYS}
    if len(set(steps.values())) != 1:
        raise UserInputError(f"{path} has per-step arrays of different [steps, robots]: {steps}")
    sizes: dict[int | str, int] = {"reward terms": terms, "feet": feet}
    for name, dims in STEP_SHAPES.items():
        array = arrays[name]
        kind = "b" if name == "foot_contact" else "f"  # bool, float
        if array.ndim != 2 + len(dims) or array.dtype.kind != kind or 0 in array.shape[:2]:
            layout = ", ".join(["steps", "robots", *map(str, dims)])
            raise UserInputError(f"{path}: {name} must be [{layout}], got {_described(array)}")
        for dim, size in zip(dims, array.shape[2:], strict=True):
            if sizes.setdefault(dim, dim if isinstance(dim, int) else size) != size:
                raise UserInputError(
                    f"{path}: {name} has {size} {dim if isinstance(dim, str) else 'values'} where "
                    f"{sizes[dim]} were expected (shape {array.shape})"
                )
        if kind == "f" and not np.isfinite(array).all():
            raise UserInputError(f"{path}: {name} holds values that are not finite")
    return {n: arrays[n] for n in STEP_ARRAYS}


def _checked_terrain(arrays: dict[str, np.ndarray], path: Path) -> dict[str, np.ndarray]:
    heights, grid = arrays["terrain_heights"], arrays["terrain_grid"]
    if heights.ndim != 2 or heights.dtype.kind != "f" or not np.isfinite(heights).all():
        raise UserInputError(
            f"{path}: terrain_heights must be finite [rows, cols], got {_described(heights)}"
        )
    if grid.shape != ((3,) if heights.size else (0,)) or grid.dtype.kind != "f":
        raise UserInputError(f"{path}: terrain_grid must be (x0, y0, resolution), got {_described(grid)}")
    return {"terrain_heights": heights, "terrain_grid": grid}


def file_reference(xml: str) -> str | None:
    """Where an MJCF text names a file to read (`<include file=..>`, or a `file`, `fileup`, ...
    attribute of a mesh, texture, heightfield, skin or model), as `<tag attr='value'>`; None if
    nowhere. Raises `ValueError` for text that is not XML."""
    for element in ElementTree.fromstring(xml).iter():
        if element.tag == "include":
            return f"<include file={element.get('file')!r}>"
        for key, value in element.attrib.items():
            if key.startswith("file"):
                return f"<{element.tag} {key}={value!r}>"
    return None


def _check_scene(rollout: Rollout, path: Path) -> None:
    """The scene compiles, from its own text alone, to the model the arrays were recorded from."""
    try:
        reference = file_reference(rollout.scene_xml)
    except ElementTree.ParseError as e:
        raise UserInputError(f"{path}: its scene_xml is not well-formed XML ({e})") from None
    if reference is not None:
        raise UserInputError(
            f"{path}: its scene_xml names a file to read, {reference}; a rollout's scene must be "
            "self-contained, and this one is not opened"
        )
    heights = rollout.terrain_heights if rollout.terrain_heights.size else None
    try:
        model = compile_xml(rollout.scene_xml, heights)
    except ValueError as e:
        raise UserInputError(f"{path}: its scene_xml does not compile: {first_line(e)}") from None
    problems = [
        (model.nq != rollout.qpos.shape[2], f"{model.nq} joint positions, the file {rollout.qpos.shape[2]}"),
        (
            model.nbody != rollout.body_pos.shape[2],
            f"{model.nbody} bodies, the file {rollout.body_pos.shape[2]}",
        ),
        (mujoco.mjtJoint.mjJNT_FREE not in model.jnt_type, "no free joint (a robot's base)"),
        (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, GROUND) < 0, f"no ground geom {GROUND!r}"),
        (
            any(
                mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, sensor_name("foot_pos", f)) < 0
                for f in rollout.foot_names
            ),
            f"not every foot of {rollout.foot_names} (a foot_pos/<foot> sensor each)",
        ),
    ]
    for bad, what in problems:
        if bad:
            raise UserInputError(f"{path}: its scene does not fit its arrays: the scene has {what}")


def _np(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy().copy()
