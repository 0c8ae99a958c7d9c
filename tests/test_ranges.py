"""Ranges of numeric settings: the messages, and a walk over every numeric field of every bundled task,
robot descriptor and term parameter, refusing values just outside each field's declared range.

The bad values come from the declarations themselves (`Range` beside each type), so a new field is
covered as soon as it exists, and a numeric field without a declaration fails here.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import typing
from collections.abc import Iterator
from typing import Any

import pytest

from locomotion.checked_dataclasses import (
    REST,
    build,
    check_params,
    keyword_parameters,
    read_toml,
    resolve_annotation,
)
from locomotion.config import TaskConfig, bundled_tasks, config_from_dict
from locomotion.env.observations import OBSERVATIONS
from locomotion.env.registry import Registry
from locomotion.env.rewards import REWARDS
from locomotion.env.terminations import TERMINATIONS
from locomotion.env.terms import check_terms
from locomotion.errors import UserInputError
from locomotion.ranges import POSITIVE, Range, range_of
from locomotion.robot import RobotDescriptor, bundled_robots
from locomotion.terrain.tiles import TILE_TYPES


def test_messages_name_the_key_the_value_and_the_range():
    cases = [
        (POSITIVE, 0.0, "sim.dt must be > 0, got 0.0"),
        (Range(ge=1), 0, "sim.dt must be >= 1, got 0"),
        (Range(gt=0, le=1), 1.5, "sim.dt must be in (0, 1], got 1.5"),
        (Range(ge=0, lt="b"), 3.0, "sim.dt must be in [0, b = 3.0), got 3.0"),
        (Range(ordered="<="), (1.0, -1.0), "sim.dt must be [lo, hi] with lo <= hi, got [1.0, -1.0]"),
        (Range(ordered="<"), (1.0, 1.0), "sim.dt must be [lo, hi] with lo < hi, got [1.0, 1.0]"),
        (
            Range(ge=0, le=1, ordered="<="),
            (0.5, 2.0),
            "sim.dt must be [lo, hi] with 0 <= lo <= hi <= 1, got [0.5, 2.0]",
        ),
        (Range(ge=1), (512, 0), "sim.dt must hold values >= 1, got [512, 0]"),
        (Range(ge=0), {"flat": 1.0, "wave": -1.0}, "sim.dt.wave must be >= 0, got -1.0"),
    ]
    for valid, value, message in cases:
        with pytest.raises(UserInputError) as error:
            valid.check(value, "sim.dt", {"b": 3.0})
        assert str(error.value) == message
    Range(ge=0, lt="b").check(2.9, "sim.dt", {"b": 3.0})  # inside: no error
    Range(ge=0, ordered="<=").check((0.0, 0.0), "sim.dt")


def test_a_relation_between_fields_is_checked_once_the_table_is_built():
    with pytest.raises(UserInputError, match=r"^eval.warmup_s must be in \[0, duration_s = 2.0\), got 3.0$"):
        config_from_dict(_raw_task("go1-flat") | {"eval": {"duration_s": 2.0, "warmup_s": 3.0}})


# --- the walk -------------------------------------------------------------------------------------


def _raw_task(name: str) -> dict[str, Any]:
    return read_toml(bundled_tasks()[name])


def _strip(tp: Any) -> Any:
    return typing.get_args(tp)[0] if typing.get_origin(tp) is typing.Annotated else tp


def _has_numbers(tp: Any) -> bool:
    """Whether a (non-dataclass) type holds ints or floats."""
    tp = _strip(tp)
    if tp in (int, float):
        return True
    if typing.get_origin(tp) is typing.Literal or dataclasses.is_dataclass(tp):
        return False
    return any(_has_numbers(arg) for arg in typing.get_args(tp) if arg is not Ellipsis)


def _numeric_fields(
    config: Any, path: tuple[str, ...] = ()
) -> Iterator[tuple[tuple[str, ...], Any, Any, dict]]:
    """(key path, annotation, value, the table's values) of every numeric field under `config`.
    A dict of tables is walked into; a dict of numbers is one field (its first key gets the bad values)."""
    hints = typing.get_type_hints(type(config), include_extras=True)
    table = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    for f in dataclasses.fields(config):
        tp, value = hints[f.name], getattr(config, f.name)
        if f.metadata.get(REST):
            continue
        if dataclasses.is_dataclass(value):
            yield from _numeric_fields(value, (*path, f.name))
        elif isinstance(value, dict) and value and dataclasses.is_dataclass(next(iter(value.values()))):
            for key, item in value.items():
                yield from _numeric_fields(item, (*path, f.name, key))
        elif _has_numbers(tp) and value != {}:  # an empty table holds no numbers to refuse
            yield (*path, f.name), tp, value, table


def _bounds(valid: Range, table: dict) -> tuple[float | None, bool, float | None, bool]:
    """(low, low is open, high, high is open), with bounds naming fields resolved from `table`."""

    def value(bound: Any) -> Any:
        return table[bound] if isinstance(bound, str) else bound

    low = value(valid.gt) if valid.gt is not None else value(valid.ge)
    high = value(valid.lt) if valid.lt is not None else value(valid.le)
    return low, valid.gt is not None, high, valid.lt is not None


def _bad_numbers(valid: Range, table: dict, integer: bool) -> list[float]:
    """Numbers just outside the range (on an open bound, or one past a closed one), and for floats
    the non-finite ones every float refuses."""
    low, low_open, high, high_open = _bounds(valid, table)
    bad: list[float] = []
    if low is not None:
        bad.append(low if low_open else low - 1)
    if high is not None:
        bad.append(high if high_open else high + 1)
    return bad if integer else [*(float(b) for b in bad), math.nan, math.inf]


def _inside(valid: Range, table: dict, integer: bool) -> tuple[float, float]:
    """Two numbers lo < hi inside the range."""
    low, _, high, _ = _bounds(valid, table)
    if low is not None and high is not None:
        lo, hi = low + (high - low) / 3, low + 2 * (high - low) / 3
    elif low is not None:
        lo, hi = low + 1, low + 2
    elif high is not None:
        lo, hi = high - 2, high - 1
    else:
        lo, hi = 0, 1
    return (int(lo), int(hi)) if integer else (float(lo), float(hi))


def _replace_first(value: Any, number: float) -> Any:
    """`value` (a number or nested tuples of them) with its first number replaced."""
    if isinstance(value, tuple):
        return (_replace_first(value[0], number), *value[1:]) if value else (number,)
    return number


def _element_type(tp: Any) -> Any:
    """int or float: the numbers a type holds."""
    tp = _strip(tp)
    return (
        tp if tp in (int, float) else _element_type(next(a for a in typing.get_args(tp) if _has_numbers(a)))
    )


def _bad_values(tp: Any, value: Any, table: dict) -> list[tuple[tuple[str, ...], Any]]:
    """(key suffix, value) pairs, each outside the declared range of a field of type `tp`."""
    valid = range_of(tp)
    assert valid is not None, "a numeric field without a Range: declare one beside its type"
    integer = _element_type(tp) is int
    numbers = _bad_numbers(valid, table, integer)
    if isinstance(value, dict):
        key = next(iter(value))
        return [((key,), bad) for bad in numbers]
    if isinstance(value, tuple) and valid.ordered:
        lo, hi = _inside(valid, table, integer)
        pairs = [(hi, lo)] + ([(lo, lo)] if valid.ordered == "<" else [])
        return [((), pair) for pair in pairs + [(bad, hi) for bad in numbers]]
    if isinstance(value, tuple):
        return [((), _replace_first(value, bad)) for bad in numbers]
    return [((), bad) for bad in numbers]


def _set(raw: dict, keys: tuple[str, ...], value: Any) -> dict:
    raw = copy.deepcopy(raw)
    node = raw
    for key in keys[:-1]:
        node = node.setdefault(key, {})
    node[keys[-1]] = _plain(value)
    return raw


def _plain(value: Any) -> Any:
    return [_plain(v) for v in value] if isinstance(value, tuple) else value


def _assert_every_bad_value_is_refused(config: Any, raw: dict, build_raw) -> int:
    refused = 0
    for path, tp, value, table in _numeric_fields(config):
        bad_values = _bad_values(tp, value, table)
        assert bad_values, f"{'.'.join(path)}: its range rules nothing out"
        for suffix, bad in bad_values:
            key = ".".join((*path, *suffix))
            with pytest.raises(UserInputError) as error:
                build_raw(_set(raw, (*path, *suffix), bad))
            assert key in str(error.value), (key, bad, str(error.value))
            refused += 1
    return refused


@pytest.mark.parametrize("name", sorted(bundled_tasks()))
def test_every_numeric_field_of_a_task_refuses_values_outside_its_range(name):
    raw = _raw_task(name)
    task = config_from_dict(raw)
    refused = _assert_every_bad_value_is_refused(task, raw, config_from_dict)
    assert refused > 300  # the walk reached the whole config, algorithms and terms included


@pytest.mark.parametrize("name", sorted(bundled_robots()))
def test_every_numeric_field_of_a_robot_refuses_values_outside_its_range(name):
    raw = read_toml(bundled_robots()[name])
    descriptor = build(RobotDescriptor, raw, where="")
    refused = _assert_every_bad_value_is_refused(descriptor, raw, lambda r: build(RobotDescriptor, r, ""))
    assert refused > 10


REGISTRIES: list[tuple[str, Registry]] = [
    ("observations.policy.terms", OBSERVATIONS),
    ("rewards", REWARDS),
    ("terminations", TERMINATIONS),
]


@pytest.mark.parametrize(("where", "registry"), REGISTRIES, ids=[r.kind for _, r in REGISTRIES])
def test_every_numeric_term_parameter_refuses_values_outside_its_range(where, registry):
    assert _refused_parameters(where, {name: registry.get(name) for name in registry.names()}) > 0


def test_every_numeric_tile_parameter_refuses_values_outside_its_range():
    assert _refused_parameters("terrain", {name: tile.make for name, tile in TILE_TYPES.items()}) > 20


def _refused_parameters(where: str, terms: dict[str, Any]) -> int:
    checked = 0
    for name, term in terms.items():
        for parameter in keyword_parameters(term).values():
            tp = resolve_annotation(term, parameter)
            if not _has_numbers(tp):
                continue
            default = parameter.default if parameter.default is not parameter.empty else 1.0
            for _, bad in _bad_values(tp, default, {}):
                key = f"{where}.{name}.{parameter.name}"
                with pytest.raises(UserInputError, match=f"^{key}"):
                    check_params(term, {parameter.name: _plain(bad)}, f"{where}.{name}")
                checked += 1
    return checked


def test_term_parameter_ranges_are_checked_with_the_task():
    raw = _set(_raw_task("go1-flat"), ("rewards", "track_lin_vel_xy", "std"), 0.0)
    with pytest.raises(UserInputError, match=r"^rewards.track_lin_vel_xy.std must be > 0, got 0.0$"):
        check_terms(config_from_dict(raw))


def test_defaults_are_inside_their_ranges():
    task = config_from_dict(_raw_task("go1-flat"))
    assert isinstance(task, TaskConfig)
    for path, tp, value, table in _numeric_fields(task):
        valid = range_of(tp)
        assert valid is not None
        valid.check(value, ".".join(path), table)
