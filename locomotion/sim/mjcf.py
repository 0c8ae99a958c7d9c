"""The robot's MJCF as a scene starts from it: read, its names checked against the descriptor, and the
descriptor's word on the file's own physics settings applied.

The file's actuators and keyframes always go (the descriptor is the one source of actuation). The
descriptor's keys, defaults first:

  option = "replace" | "keep"     the file's <option> gives way to the project's: MuJoCo's defaults
                                  with the implicitfast integrator. "keep" keeps it. Either way the
                                  timestep is the task's sim.dt.
  self_collision = false | true   false: every colliding robot geom collides with the ground only
                                  (contype 0, conaffinity 1; the ground has contype 1, conaffinity 0)
                                  and the file's <pair>s go. true keeps the file's contype/conaffinity.
  collision_pairs = [[a, b]]      bodies or geoms that collide all the same: one <pair> per two of
                                  their colliding geoms, with the larger condim and friction of the two
  foot_condim = 3 | 4 | 6         condim of the foot geoms (`parts.touching_geoms`)
  visual_meshes = "keep" | "drop" "drop": every mesh geom and mesh asset goes, so that the mesh files
                                  need not exist; the viewer then draws the collision geoms

What these change in a file is said in one note, printed once per process.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from locomotion.errors import UserInputError, note
from locomotion.robot import RobotDescriptor, check_names
from locomotion.sim.parts import Part, body_names, body_of, colliding, find_parts, touching_geoms

PROJECT_INTEGRATOR = mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # the PD's kd term integrates implicitly
# mjOption's fields in the order of the bits of `MjSpec.authored.option` (mjxmacro.h's MJOPTION_FIELDS)
OPTION_FIELDS = (
    "timestep",
    "impratio",
    "tolerance",
    "ls_tolerance",
    "noslip_tolerance",
    "ccd_tolerance",
    "sleep_tolerance",
    "gravity",
    "wind",
    "magnetic",
    "density",
    "viscosity",
    "o_margin",
    "o_solref",
    "o_solimp",
    "o_friction",
    "integrator",
    "cone",
    "jacobian",
    "solver",
    "iterations",
    "ls_iterations",
    "noslip_iterations",
    "ccd_iterations",
    "disableflags",
    "enableflags",
    "disableactuator",
    "sdf_initpoints",
    "sdf_iterations",
)
_ENUMS = {
    "integrator": mujoco.mjtIntegrator,
    "cone": mujoco.mjtCone,
    "jacobian": mujoco.mjtJacobian,
    "solver": mujoco.mjtSolver,
}


@dataclass(frozen=True)
class RobotMjcf:
    """The robot's spec, ready for the ground, actuators and sensors, and its named parts."""

    spec: mujoco.MjSpec
    feet: tuple[Part, ...]
    falls: tuple[Part, ...]  # fall_bodies
    undesired: tuple[Part, ...]  # undesired_contact_bodies


def robot_mjcf(robot: RobotDescriptor, dt: float) -> RobotMjcf:
    """Read the robot's MJCF and apply the descriptor: its names checked, its physics settings applied
    (one note says what changed), `dt` as the timestep."""
    spec = _read(robot)
    changes = _drop_meshes(spec) if robot.visual_meshes == "drop" else []
    source = robot.source
    hinges = [j.name for j in spec.joints if j.type != mujoco.mjtJoint.mjJNT_FREE]
    for key, check in (
        ("joints", lambda: check_names("joint", robot.joints, hinges)),
        ("base_body", lambda: check_names("body", [robot.base_body], body_names(spec), plural="bodies")),
    ):
        try:
            check()
        except UserInputError as e:
            raise UserInputError(f"{source}: {key}: {e}") from None
    if not any(j.type == mujoco.mjtJoint.mjJNT_FREE for j in spec.body(robot.base_body).joints):
        raise UserInputError(f"{source}: base_body {robot.base_body!r} has no free joint")
    feet = find_parts(spec, robot.feet, "feet", source)
    falls = find_parts(spec, robot.fall_bodies, "fall_bodies", source)
    undesired = find_parts(spec, robot.undesired_contact_bodies, "undesired_contact_bodies", source)
    for key, parts in (("fall_bodies", falls), ("undesired_contact_bodies", undesired)):
        _check_apart_from_feet(spec, robot, key, parts, feet)
    changes += _set_option(spec, robot, dt)
    changes += _set_foot_condim(spec, robot, feet)  # first: a pair takes its geoms' condim
    changes += _set_collisions(spec, robot)
    if changes:
        note(f"{source} changes its MJCF's physics: {'; '.join(changes)}")
    return RobotMjcf(spec, feet, falls, undesired)


def compile_spec(spec: mujoco.MjSpec, robot: RobotDescriptor) -> mujoco.MjModel:
    """`spec.compile()`, whose errors are one line naming the files; a missing mesh file names the
    option that does without it."""
    try:
        return spec.compile()
    except ValueError as e:
        missing = re.search(r"Error opening file '([^']*)'", str(e))
        mesh_files = [m.file for m in spec.meshes if m.file]
        if missing and any(missing.group(1).endswith(f) for f in mesh_files):
            path = robot.mjcf.parent / missing.group(1)
            raise UserInputError(
                f"{robot.source}: the mesh file {path} of {robot.mjcf.name} is missing: copy the robot's "
                f'mesh files there, or set visual_meshes = "drop" in {robot.source.name} to simulate and '
                "draw it without its meshes"
            ) from None
        raise UserInputError(f"{robot.source}: cannot compile {robot.mjcf}: {_one_line(e)}") from None


def _read(robot: RobotDescriptor) -> mujoco.MjSpec:
    try:
        spec = mujoco.MjSpec.from_file(str(robot.mjcf))
    except ValueError as e:
        raise UserInputError(f"{robot.source}: cannot read its MJCF {robot.mjcf}: {_one_line(e)}") from None
    # The descriptor is the one source of actuation: drop the file's own actuators, and the
    # keyframes whose ctrl would no longer fit.
    for element in [*spec.actuators, *spec.keys]:
        spec.delete(element)
    return spec


def _one_line(error: Exception) -> str:
    """MuJoCo's error text (`Error: what` and an `Element ..., line N` line) as one line."""
    lines = [line.strip().removeprefix("Error: ") for line in str(error).strip().splitlines() if line.strip()]
    if not lines:
        return type(error).__name__
    return lines[0] + (f" ({'; '.join(lines[1:])})" if len(lines) > 1 else "")


def _drop_meshes(spec: mujoco.MjSpec) -> list[str]:
    """Remove every geom drawn from a mesh (or fitted to one) and every mesh asset."""
    geoms = [g for g in spec.geoms if g.type == mujoco.mjtGeom.mjGEOM_MESH or g.meshname]
    touching = sum(colliding(g) for g in geoms)
    meshes = list(spec.meshes)
    for element in [*geoms, *meshes]:
        spec.delete(element)
    if not geoms and not meshes:
        return []
    collided = f" ({touching} of them colliding)" if touching else ""
    return [f'visual_meshes = "drop" removed {len(geoms)} mesh geoms{collided} and {len(meshes)} meshes']


def _check_apart_from_feet(
    spec: mujoco.MjSpec, robot: RobotDescriptor, key: str, parts: Sequence[Part], feet: Sequence[Part]
) -> None:
    """A fall or undesired-contact part must not see a foot's contacts: each step would count."""
    foot_geoms = [(g, foot) for foot in feet for g in touching_geoms(spec, foot)]
    for part in parts:
        for geom in touching_geoms(spec, part):
            foot = next((f for g, f in foot_geoms if g == geom), None)
            if foot is not None:
                raise UserInputError(
                    f"{robot.source}: {key}: {part.kind} {part.name!r} holds foot {foot.kind} {foot.name!r}, "
                    f"so every step would count as its contact; name {body_of(spec, part).name!r}'s other "
                    "geoms instead (name them in the MJCF if they have no names)"
                )


def _set_option(spec: mujoco.MjSpec, robot: RobotDescriptor, dt: float) -> list[str]:
    """The project's <option> (or the file's, with option = "keep"), with timestep `dt`; what the file
    set that this changes."""
    bits = spec.authored.option
    authored = [name for bit, name in enumerate(OPTION_FIELDS) if bits >> bit & 1]
    if spec.authored.disableflags or spec.authored.enableflags:  # <flag> sets these
        authored += [f for f in ("disableflags", "enableflags") if f not in authored]
    before = {name: np.copy(getattr(spec.option, name)) for name in authored}
    if robot.option == "replace":
        defaults = mujoco.MjSpec().option
        for name in authored:
            setattr(spec.option, name, getattr(defaults, name))
        spec.option.integrator = PROJECT_INTEGRATOR
    spec.option.timestep = dt
    changed = [
        f"{name} {_option_text(name, before[name])} -> {_option_text(name, getattr(spec.option, name))}"
        for name in authored
        if not np.array_equal(before[name], getattr(spec.option, name))
    ]
    if not changed:
        return []
    if robot.option == "keep":
        return [f"timestep {_option_text('timestep', before['timestep'])} -> {dt:g} (the task's sim.dt)"]
    return [f'<option> replaced ({", ".join(changed)}; option = "keep" keeps the file\'s)']


def _option_text(name: str, value: Any) -> str:
    if name in _ENUMS:
        return _ENUMS[name](int(value)).name.split("_", 1)[1].lower()
    if np.ndim(value):
        return "[" + " ".join(f"{x:g}" for x in np.ravel(value)) + "]"
    return f"{value:g}"


def _set_collisions(spec: mujoco.MjSpec, robot: RobotDescriptor) -> list[str]:
    """Without self-collision, the robot's colliding geoms collide with the ground only, and
    `collision_pairs` collide through explicit <pair>s."""
    if robot.self_collision:
        if robot.collision_pairs:
            raise UserInputError(
                f"{robot.source}: collision_pairs opt pairs back in when self_collision = false; with "
                "self_collision = true the file's contype/conaffinity decide, and a pair would collide twice"
            )
        return []
    geoms = [g for g in spec.geoms if g.parent != spec.worldbody and colliding(g)]
    self_pairs = _self_pairs(spec, geoms)
    for geom in geoms:
        geom.contype, geom.conaffinity = 0, 1
    file_pairs = list(spec.pairs)
    for pair in file_pairs:
        spec.delete(pair)
    for a, b in robot.collision_pairs:
        first, second = find_parts(spec, (a, b), "collision_pairs", robot.source)
        for part in (first, second):
            if part.kind == "site":
                raise UserInputError(
                    f"{robot.source}: collision_pairs name bodies or geoms; {part.name!r} is a site"
                )
        for g1, g2 in itertools.product(touching_geoms(spec, first), touching_geoms(spec, second)):
            _add_pair(spec, g1, g2)
    changes = []
    if self_pairs or file_pairs:
        removed = f" and its {len(file_pairs)} <pair>s removed" if file_pairs else ""
        changes.append(
            f"self-collision off ({self_pairs} geom pairs of the robot no longer collide{removed}; "
            "self_collision = true keeps the file's contype/conaffinity)"
        )
    return changes


def _self_pairs(spec: mujoco.MjSpec, geoms: Sequence[mujoco.MjsGeom]) -> int:
    """Geom pairs of different bodies, neither the other's parent, that the file lets collide."""
    count = 0
    for a, b in itertools.combinations(geoms, 2):
        body_a, body_b = a.parent, b.parent
        related = body_a == body_b or body_a.parent == body_b or body_b.parent == body_a
        if not related and (a.contype & b.conaffinity or b.contype & a.conaffinity):
            count += 1
    return count


def _add_pair(spec: mujoco.MjSpec, g1: mujoco.MjsGeom, g2: mujoco.MjsGeom) -> None:
    """An explicit contact pair with the larger condim and friction of the two geoms."""
    for geom in (g1, g2):
        if not geom.name:  # a pair names its geoms
            geom.name = _free_name(spec, f"{geom.parent.name}_geom")
    slide, spin, roll = np.maximum(g1.friction, g2.friction)
    spec.add_pair(
        geomname1=g1.name,
        geomname2=g2.name,
        condim=max(g1.condim, g2.condim),
        friction=[slide, slide, spin, roll, roll],
    )


def _free_name(spec: mujoco.MjSpec, stem: str) -> str:
    taken = {g.name for g in spec.geoms}
    return next(f"{stem}{i}" for i in itertools.count() if f"{stem}{i}" not in taken)


def _set_foot_condim(spec: mujoco.MjSpec, robot: RobotDescriptor, feet: Sequence[Part]) -> list[str]:
    geoms = [g for foot in feet for g in touching_geoms(spec, foot)]
    before = sorted({g.condim for g in geoms if g.condim != robot.foot_condim})
    for geom in geoms:
        geom.condim = robot.foot_condim
    if not before:
        return []
    return [f"foot condim {'/'.join(map(str, before))} -> {robot.foot_condim} (foot_condim)"]
