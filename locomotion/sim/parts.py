"""Parts of a robot that the descriptor names: a foot, or a part whose ground contact is a fall or is
penalized, is a body, a geom or a site of the MJCF.

A name is looked up among the bodies, then the geoms, then the sites; the first kind that has it
wins. What the scene's sensors read of a part:
  contact   body: any of its geoms on the ground; geom: that geom; site: a contact with the ground
            whose point lies inside the site's volume (MuJoCo's contact sensor `site`)
  position  body: its centre of mass; geom, site: its centre
  velocity  the linear velocity of that point
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import mujoco

from locomotion.errors import UserInputError, did_you_mean

Kind = Literal["body", "geom", "site"]
OBJECT_TYPE: dict[Kind, mujoco.mjtObj] = {
    "body": mujoco.mjtObj.mjOBJ_BODY,
    "geom": mujoco.mjtObj.mjOBJ_GEOM,
    "site": mujoco.mjtObj.mjOBJ_SITE,
}


@dataclass(frozen=True)
class Part:
    name: str
    kind: Kind


def body_names(spec: mujoco.MjSpec) -> list[str]:
    """The named bodies, without the world."""
    return [b.name for b in spec.bodies if b.name and b.name != "world"]


def find_parts(spec: mujoco.MjSpec, names: Sequence[str], key: str, source: Path) -> tuple[Part, ...]:
    """Each name of the descriptor's `key` as a body, geom or site of `spec`; an unknown name fails,
    listing the valid ones of each kind. `source` is the descriptor file, named in the error."""
    kinds: dict[Kind, list[str]] = {
        "body": body_names(spec),
        "geom": [g.name for g in spec.geoms if g.name],
        "site": [s.name for s in spec.sites if s.name],
    }
    parts = []
    for name in names:
        kind = next((k for k, valid in kinds.items() if name in valid), None)
        if kind is None:
            hint = did_you_mean(name, [n for valid in kinds.values() for n in valid])
            raise UserInputError(
                f"{source}: {key}: unknown body, geom or site {name!r}.{hint} Valid bodies are: "
                f"{sorted(kinds['body'])}; geoms: {sorted(kinds['geom'])}; sites: {sorted(kinds['site'])}"
            )
        parts.append(Part(name, kind))
    return tuple(parts)


def body_of(spec: mujoco.MjSpec, part: Part) -> mujoco.MjsBody:
    """The body that holds `part` (a body holds itself)."""
    if part.kind == "body":
        return spec.body(part.name)
    element = spec.geom(part.name) if part.kind == "geom" else spec.site(part.name)
    return element.parent


def colliding(geom: mujoco.MjsGeom) -> bool:
    return bool(geom.contype or geom.conaffinity)


def touching_geoms(spec: mujoco.MjSpec, part: Part) -> list[mujoco.MjsGeom]:
    """The colliding geoms whose ground contact the part's contact sensor can see: a body's own, the
    geom itself, or a site's body's (a site sees the contacts inside it, of whatever geom)."""
    if part.kind == "geom":
        return [spec.geom(part.name)]
    return [g for g in body_of(spec, part).geoms if colliding(g)]


def model_id(model: mujoco.MjModel, part: Part) -> int:
    return mujoco.mj_name2id(model, OBJECT_TYPE[part.kind], part.name)
