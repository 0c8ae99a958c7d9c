"""Robot descriptors: the TOML file beside each MJCF that says how to drive the robot.

A descriptor names the actuated joints (in action order), the default standing pose, PD gains and
limits per joint group, the feet, the base, the parts whose ground contact means a fall, and
optionally parts whose ground contact is only penalized. Feet and those parts are bodies, geoms or
sites of the MJCF (a name is looked up in that order). It also says what becomes of the file's own
physics settings (`<option>`, self-collision, the feet's condim, mesh geoms; `locomotion.sim.mjcf`).
Patterns are regular expressions matched against whole joint names, as in mjlab and Isaac Lab.
Every error about a descriptor names its file.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal, TypeVar

import numpy as np

from locomotion.checked_dataclasses import LOADED, build, read_toml
from locomotion.errors import UserInputError, unknown_name
from locomotion.paths import data_dir, resolve
from locomotion.ranges import FINITE, NON_NEGATIVE, POSITIVE

V = TypeVar("V")


@dataclass(frozen=True)
class ActuatorGroup:
    """PD gains and motor limits shared by the joints that `joints` (a regex) matches."""

    joints: str
    kp: Annotated[float, NON_NEGATIVE]  # N·m/rad
    kd: Annotated[float, NON_NEGATIVE]  # N·m·s/rad
    effort_limit: Annotated[float, POSITIVE]  # N·m: |τ| is clipped here
    # rad/s, optional: the motor's. Not simulated: MuJoCo's position actuators clip the torque
    # only, and sim-to-sim (deploy.py) runs the same actuators; the safety filter keeps to it.
    velocity_limit: Annotated[float | None, POSITIVE] = None


@dataclass(frozen=True)
class RobotDescriptor:
    name: str
    mjcf: Path  # resolved against the descriptor's folder when loaded
    base_body: str
    joints: tuple[str, ...]
    feet: tuple[str, ...]  # bodies, geoms or sites: where foot contact, position and velocity are read
    fall_bodies: tuple[str, ...]  # bodies, geoms or sites: their ground contact ends an episode
    action_scale: Annotated[float, POSITIVE]
    default_pose: Annotated[dict[str, float], FINITE]
    actuators: dict[str, ActuatorGroup]
    undesired_contact_bodies: tuple[str, ...] = ()  # likewise; ground contact here is penalized, not fatal
    # What becomes of the MJCF's own physics settings (`locomotion.sim.mjcf`):
    option: Literal["replace", "keep"] = "replace"  # the file's <option>: the project's instead, or kept
    self_collision: bool = False  # False: every robot geom collides with the ground only
    collision_pairs: tuple[tuple[str, str], ...] = ()  # bodies or geoms that collide all the same
    foot_condim: Literal[3, 4, 6] = 3  # of the foot geoms: sliding (3), + torsional (4), + rolling (6)
    visual_meshes: Literal["keep", "drop"] = "keep"  # "drop": no mesh geoms or mesh assets (or files)
    source: Path = field(default=Path("robot.toml"), metadata={LOADED: True})  # the descriptor file


@dataclass(frozen=True)
class JointTable:
    """Per-joint values in action order, resolved from the descriptor's patterns."""

    names: tuple[str, ...]
    default_pos: np.ndarray  # [nj] rad
    kp: np.ndarray  # [nj]
    kd: np.ndarray  # [nj]
    effort_limit: np.ndarray  # [nj]
    velocity_limit: np.ndarray  # [nj] rad/s, inf where the descriptor gives none


def bundled_robots() -> dict[str, Path]:
    """Name -> descriptor path of every robot shipped in `robots/`."""
    return {p.parent.name: p for p in sorted(data_dir("robots").glob("*/*.toml")) if p.stem == p.parent.name}


def load_robot(name_or_path: str | Path) -> RobotDescriptor:
    """Load a bundled robot by name (`go1`) or any descriptor by path (`my/robot.toml`)."""
    path = resolve("robot", name_or_path, bundled_robots())
    raw = read_toml(path)  # names the file in its own errors
    try:
        descriptor = build(RobotDescriptor, raw, where="")
    except UserInputError as e:
        raise UserInputError(f"{path}: {e}") from None
    mjcf = (path.parent / descriptor.mjcf).resolve()
    descriptor = dataclasses.replace(descriptor, mjcf=mjcf, source=path)
    if not descriptor.mjcf.is_file():
        raise UserInputError(f"{path}: MJCF file not found: {descriptor.mjcf} (named by its mjcf)")
    return descriptor


def joint_table(robot: RobotDescriptor) -> JointTable:
    """Resolve the pose and gain patterns to one value per actuated joint."""
    try:
        groups = match_patterns({g.joints: g for g in robot.actuators.values()}, robot.joints, "actuators")
        default_pos = match_patterns(robot.default_pose, robot.joints, "default_pose")
    except UserInputError as e:
        raise UserInputError(f"{robot.source}: {e}") from None
    return JointTable(
        names=robot.joints,
        default_pos=np.array(default_pos),
        kp=np.array([g.kp for g in groups]),
        kd=np.array([g.kd for g in groups]),
        effort_limit=np.array([g.effort_limit for g in groups]),
        velocity_limit=np.array([np.inf if g.velocity_limit is None else g.velocity_limit for g in groups]),
    )


def match_patterns(patterns: Mapping[str, V], names: Sequence[str], what: str) -> list[V]:
    """The value of the one pattern that fully matches each name. Each pattern must match something."""
    compiled = {p: re.compile(p) for p in patterns}
    values = []
    for name in names:
        hits = [p for p, rx in compiled.items() if rx.fullmatch(name)]
        if len(hits) != 1:
            problem = "matches no pattern" if not hits else f"matches several patterns {hits}"
            raise UserInputError(f"{what}: joint {name!r} {problem}; patterns are {list(patterns)}")
        values.append(patterns[hits[0]])
    for pattern, rx in compiled.items():
        if not any(rx.fullmatch(n) for n in names):
            raise UserInputError(f"{what}: pattern {pattern!r} matches no joint; joints are {list(names)}")
    return values


def check_names(kind: str, names: Sequence[str], valid: Sequence[str], plural: str | None = None) -> None:
    """Raise, listing the valid names, if any of `names` is not among `valid`."""
    for name in names:
        if name not in valid:
            raise unknown_name(kind, name, valid, plural)
