"""Valid ranges of numeric settings, declared beside their types and checked when a config is built.

    dt: Annotated[float, POSITIVE] = 0.005
    friction: Annotated[tuple[float, float], Range(ge=0, ordered="<=")] = (0.4, 1.25)
    learning_starts: Annotated[int, Range(gt="n_step", le="buffer_steps")] = 10

A `Range` bounds a number, or each number of a tuple or a dict's values; `ordered` makes a pair a
range [lo, hi] whose ends must be in order. A bound that is a string names another field of the same
table, for relations between settings. `checked_dataclasses.build` checks every `Annotated` field (and
every term parameter, through the registry) and raises `UserInputError` naming the key, its value and
the range. Every float must also be finite, which `checked_dataclasses` checks for all floats, ranged
or not.
"""

from __future__ import annotations

import typing
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

from locomotion.errors import UserInputError

Bound = float | str | None  # a number, the name of a sibling field, or no bound


@dataclass(frozen=True)
class Range:
    gt: Bound = None
    ge: Bound = None
    lt: Bound = None
    le: Bound = None
    ordered: Literal["<=", "<"] | None = None  # a pair [lo, hi] with lo <= hi (or lo < hi)

    def siblings(self) -> tuple[str, ...]:
        """The fields of the same table that the bounds name."""
        return tuple(b for b in (self.gt, self.ge, self.lt, self.le) if isinstance(b, str))

    def check(self, value: Any, where: str, fields: Mapping[str, Any] | None = None) -> None:
        """Raise unless `value` is in range. Bounds that name fields need `fields` (the table's values)."""
        bounds = _Resolved(self, fields or {})
        if isinstance(value, Mapping):
            for key, item in value.items():
                self.check(item, f"{where}.{key}", fields)
        elif isinstance(value, tuple) and self.ordered:
            low, high = value
            in_order = low < high if self.ordered == "<" else low <= high
            if not (in_order and bounds.holds(low) and bounds.holds(high)):
                raise UserInputError(f"{where} must be [lo, hi] with {bounds.chain()}, got {list(value)}")
        elif isinstance(value, tuple):
            if not all(bounds.holds(item) for item in _numbers(value)):
                raise UserInputError(f"{where} must hold values {bounds.text()}, got {_plain(value)}")
        elif not bounds.holds(value):
            raise UserInputError(f"{where} must be {bounds.text()}, got {value!r}")

    def describe(self, fields: Mapping[str, Any] | None = None) -> str:
        """The rule as `check`'s errors state it: `> 0`, `[lo, hi] with 0 <= lo <= hi`, ..."""
        bounds = _Resolved(self, fields or {})
        return f"[lo, hi] with {bounds.chain()}" if self.ordered else bounds.text()


class _Resolved:
    """A range's bounds with the sibling fields they name replaced by those fields' values."""

    def __init__(self, spec: Range, fields: Mapping[str, Any]):
        self.spec = spec
        self.fields = fields

    def _value(self, bound: Bound) -> float | None:
        return self.fields[bound] if isinstance(bound, str) else bound

    def holds(self, x: float) -> bool:
        gt, ge, lt, le = (self._value(b) for b in (self.spec.gt, self.spec.ge, self.spec.lt, self.spec.le))
        return (
            (gt is None or x > gt)
            and (ge is None or x >= ge)
            and (lt is None or x < lt)
            and (le is None or x <= le)
        )

    def _name(self, bound: Bound) -> str:
        return f"{bound} = {self.fields[bound]!r}" if isinstance(bound, str) else f"{bound!r}"

    def text(self) -> str:
        """`> 0`, `>= 1`, `in (0, 1]`, `< duration_s = 10.0`, or `finite` when unbounded."""
        s = self.spec
        low = ("(", ">", s.gt) if s.gt is not None else ("[", ">=", s.ge) if s.ge is not None else None
        high = (")", "<", s.lt) if s.lt is not None else ("]", "<=", s.le) if s.le is not None else None
        if low and high:
            return f"in {low[0]}{self._name(low[2])}, {self._name(high[2])}{high[0]}"
        if low:
            return f"{low[1]} {self._name(low[2])}"
        if high:
            return f"{high[1]} {self._name(high[2])}"
        return "finite"

    def chain(self) -> str:
        """A pair's rule as one chain: `lo <= hi`, `0 <= lo <= hi`, `0 < lo <= hi <= 1`."""
        s = self.spec
        low = (s.gt, "<") if s.gt is not None else (s.ge, "<=") if s.ge is not None else None
        high = (s.lt, "<") if s.lt is not None else (s.le, "<=") if s.le is not None else None
        text = f"lo {s.ordered} hi"
        if low:
            text = f"{self._name(low[0])} {low[1]} {text}"
        if high:
            text = f"{text} {high[1]} {self._name(high[0])}"
        return text


def _numbers(value: Any) -> list[float]:
    """The numbers of a number or a (nested) tuple of them."""
    if isinstance(value, tuple):
        return [x for item in value for x in _numbers(item)]
    return [value]


def _plain(value: Any) -> Any:
    """Tuples as lists, as a task file writes them."""
    return [_plain(v) for v in value] if isinstance(value, tuple) else value


def range_of(annotation: Any) -> Range | None:
    """The `Range` of an `Annotated[...]` type, or None."""
    if typing.get_origin(annotation) is typing.Annotated:
        return next((m for m in annotation.__metadata__ if isinstance(m, Range)), None)
    return None


FINITE = Range()  # any finite number (every float must be finite anyway)
POSITIVE = Range(gt=0)
NON_NEGATIVE = Range(ge=0)
AT_LEAST_ONE = Range(ge=1)
FRACTION = Range(ge=0, le=1)  # probabilities and shares
DISCOUNT = Range(gt=0, le=1)
ORDERED = Range(ordered="<=")  # a range [lo, hi] of any finite numbers
