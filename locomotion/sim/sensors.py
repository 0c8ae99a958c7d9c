"""The scene's sensors, in one table: each row is a block of one MuJoCo sensor per robot part.

A row's sensors are named `<row name>/<part name>` and lie one after another in sensordata, `width`
values each, so the env reads a whole block as one [N, count, width] view, by the row's name
(`RobotState.sensors[name]`). A new body quantity for a term is one row here and the term that
reads it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import mujoco

from locomotion.sim.parts import OBJECT_TYPE, Part

# The descriptor's part lists (RobotDescriptor fields) that a row can cover.
PartGroup = Literal["feet", "fall_bodies", "undesired_contact_bodies"]

_CONTACT, _FRAMEPOS, _FRAMELINVEL = (
    mujoco.mjtSensor.mjSENS_CONTACT,
    mujoco.mjtSensor.mjSENS_FRAMEPOS,
    mujoco.mjtSensor.mjSENS_FRAMELINVEL,
)
_FOUND, _FORCE = 1, 2  # bits of a contact sensor's `data` attribute: which values it reports
_REDUCE_NETFORCE = 3  # a contact sensor's `reduce`: all of a part's contacts summed into one


@dataclass(frozen=True)
class SensorKind:
    """One row of `SENSORS`: a sensor of `type` on every part of `parts`."""

    name: str  # the block's name; each sensor is `<name>/<part>`
    parts: PartGroup
    type: mujoco.mjtSensor  # a contact sensor reads the part's contacts with the ground
    width: int  # values per part in sensordata (MuJoCo's sensor_dim; `sensor_blocks` checks it)
    contact_data: int = 0  # contact sensors only: the values reported, bits of `_FOUND | _FORCE`


SENSORS: tuple[SensorKind, ...] = (
    SensorKind("foot_contact", "feet", _CONTACT, 4, _FOUND | _FORCE),  # contacts found, net force xyz
    SensorKind("foot_pos", "feet", _FRAMEPOS, 3),  # world position, m
    SensorKind("foot_vel", "feet", _FRAMELINVEL, 3),  # world linear velocity, m/s
    SensorKind("fall_contact", "fall_bodies", _CONTACT, 1, _FOUND),  # contacts found
    SensorKind("undesired_contact", "undesired_contact_bodies", _CONTACT, 1, _FOUND),  # contacts found
)


@dataclass(frozen=True)
class SensorBlock:
    """`count` consecutive sensors of `width` values each, starting at `adr` in sensordata."""

    adr: int
    count: int
    width: int

    @property
    def stop(self) -> int:
        return self.adr + self.count * self.width


def sensor_name(block: str, part: str) -> str:
    """The MuJoCo name of `block`'s sensor on `part`, e.g. `foot_pos/FR`."""
    return f"{block}/{part}"


def add_sensors(spec: mujoco.MjSpec, parts: Mapping[PartGroup, Sequence[Part]], ground: str) -> None:
    """Every row's sensor on each of its parts, in table order; contact sensors read contacts with
    the geom named `ground`."""
    for row in SENSORS:
        for part in parts[row.parts]:
            name, objtype = sensor_name(row.name, part.name), OBJECT_TYPE[part.kind]
            if row.type == _CONTACT:
                spec.add_sensor(
                    name=name,
                    type=row.type,
                    objtype=objtype,
                    objname=part.name,
                    reftype=mujoco.mjtObj.mjOBJ_GEOM,
                    refname=ground,
                    intprm=[row.contact_data, _REDUCE_NETFORCE, 1],  # data, reduce, one slot
                )
            else:
                spec.add_sensor(name=name, type=row.type, objtype=objtype, objname=part.name)


def sensor_blocks(model: mujoco.MjModel, parts: Mapping[PartGroup, Sequence[Part]]) -> dict[str, SensorBlock]:
    """Each row's block in the compiled `model`, by row name. A row whose group has no parts (a robot
    may have no undesired-contact bodies) gets an empty block, so that terms read [N, 0, width]."""
    blocks = {}
    for row in SENSORS:
        ids = [model.sensor(sensor_name(row.name, part.name)).id for part in parts[row.parts]]
        adr = int(model.sensor_adr[ids[0]]) if ids else 0
        assert all(model.sensor_dim[i] == row.width for i in ids), f"{row.name}: not {row.width} wide"
        assert [model.sensor_adr[i] for i in ids] == [adr + k * row.width for k in range(len(ids))], (
            f"{row.name}: sensors not contiguous"
        )
        blocks[row.name] = SensorBlock(adr=adr, count=len(ids), width=row.width)
    return blocks
