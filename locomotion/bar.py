"""A tracking bar: the most lin-vel error, yaw-rate error and fall rate a policy may show in
`locomotion eval` (its overall metrics). Light, so that a command can check a bar it was given
before the simulator loads; `locomotion.time_to_bar` finds when a run first meets one."""

from __future__ import annotations

import math
from dataclasses import dataclass

from locomotion.errors import UserInputError


@dataclass(frozen=True)
class Bar:
    lin: float  # m/s, most lin-vel error
    yaw: float  # rad/s, most yaw-rate error
    falls: float  # most fall rate

    def met(self, m: dict[str, float]) -> bool:
        return (
            m["lin_vel_error"] <= self.lin
            and m["yaw_rate_error"] <= self.yaw
            and m["fall_rate"] <= self.falls
        )


def parse_bar(text: str) -> Bar:
    """`--bar LIN,YAW,FALLS`, e.g. `0.15,0.2,0.02` (m/s, rad/s, a fraction)."""
    try:
        lin, yaw, falls = (float(part) for part in text.split(","))
    except ValueError:
        raise UserInputError(
            f"--bar expects LIN,YAW,FALLS (m/s, rad/s, fraction), e.g. 0.15,0.2,0.02; got {text!r}"
        ) from None
    for name, value, most in (("LIN", lin, math.inf), ("YAW", yaw, math.inf), ("FALLS", falls, 1.0)):
        if not 0 <= value <= most:  # NaN fails too
            raise UserInputError(f"--bar {text}: {name} {value:g} must be in [0, {most:g}]")
    return Bar(lin, yaw, falls)
