"""Held-out terrains: one tile of one type, with parameters the level tables never reach.

A spec `TYPE:PARAM=VALUE,...` (`stairs_up:step_height=0.18`, `slope_up:degrees=25`,
`stepping_stones:gap=0.25`) becomes a grid of one tile of that type whose named parameters are
fixed at those values; the others keep the easiest values of the task's level table.
"""

from __future__ import annotations

import dataclasses

from locomotion.config import TerrainConfig
from locomotion.errors import UserInputError
from locomotion.terrain.grid import generate, level_params


def held_out_terrain(cfg: TerrainConfig, spec: str) -> TerrainConfig:
    """The one-tile terrain of `spec`, on `cfg`'s resolution, seed and level ranges. Every error
    (unknown type or parameter, a value that is no number, out of range or beyond what the
    heightfield can make) is a `UserInputError` naming the bad part."""
    name, _, settings = spec.partition(":")
    params: dict[str, float] = {}
    for item in filter(None, settings.split(",")):
        key, equals, text = (part.strip() for part in item.partition("="))
        if not equals:
            raise UserInputError(f"--terrain {spec!r}: {item!r} is not PARAM=VALUE")
        try:
            params[key] = float(text)
        except ValueError:
            raise UserInputError(f"--terrain {spec!r}: {key}={text!r} is not a number") from None
    ranges = cfg.level_ranges.get(name, {}) | {key: (value, value) for key, value in params.items()}
    terrain = dataclasses.replace(
        cfg,
        kind="grid",
        num_levels=1,
        num_cols=1,
        proportions={name: 1.0},
        level_ranges=cfg.level_ranges | {name: ranges},
    )
    try:
        level_params(terrain, name, 0.0, where=name)  # the type and the spec's parameters, by their names
        generate(terrain)  # and what the heightfield can make
    except UserInputError as e:
        raise UserInputError(f"--terrain {spec!r}: {e}") from None
    return terrain
