"""A resolved task as TOML, every key annotated with its type, range and default (`locomotion config`).

    dt = 0.005  # float, > 0; default 0.005

Term tables list every parameter of their term: those the task sets as keys, the others as comments
holding their defaults. The output is a task file: `locomotion train task.toml` trains the same task.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import re
import types
import typing
from pathlib import Path
from typing import Any

from locomotion.checked_dataclasses import LOADED, REST, keyword_parameters, resolve_annotation
from locomotion.config import TaskConfig
from locomotion.env.observations import OBSERVATIONS
from locomotion.env.registry import Registry
from locomotion.env.rewards import REWARDS
from locomotion.env.terminations import TERMINATIONS
from locomotion.env.terms import check_terms
from locomotion.ranges import range_of
from locomotion.terrain.grid import level_params

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def annotated_toml(task: TaskConfig) -> str:
    check_terms(task)  # an unknown term or a bad parameter is an error here too
    for name in task.terrain.level_ranges:  # and so is a tile type's
        level_params(task.terrain, name, 0.0)
    lines = [
        f"# {task.name}: {task.description}".rstrip(": "),
        "# key = value  # type, range; default (`--set key=value` overrides any key)",
    ]
    _table(task, "", None, lines)
    return "\n".join(lines) + "\n"


Term = tuple[Registry, str]  # a term table's registry and term name


def _table(config: Any, path: str, term: Term | None, lines: list[str], preset: Any = None) -> None:
    """The keys of the dataclass `config` at `path`, then its sub-tables. Keys a file leaves out take
    `preset`'s values where the table's field has a default instance (as `[algo.ddpg]` does), else
    the class's defaults."""
    hints = typing.get_type_hints(type(config), include_extras=True)
    values = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    tables: list[tuple[str, Any, Term | None, Any]] = []
    for f in dataclasses.fields(config):
        value, hint = values[f.name], hints[f.name]
        if f.metadata.get(LOADED):
            continue
        if f.metadata.get(REST):
            assert term is not None, f"{path}: term parameters outside a term table"
            _term_parameters(*term, value, lines)
        elif dataclasses.is_dataclass(value):
            sub_preset = f.default if dataclasses.is_dataclass(f.default) else None
            tables.append((_join(path, f.name), value, None, sub_preset))
        elif isinstance(value, dict) and value and all(dataclasses.is_dataclass(v) for v in value.values()):
            registry = _REGISTRIES.get(f.name)
            for name, entry in value.items():
                tables.append(
                    (_join(path, f.name, name), entry, (registry, name) if registry else None, None)
                )
        else:
            default = getattr(preset, f.name) if preset is not None else _default(f)
            lines.append(_line(f.name, value, hint, default, values))
    for sub_path, sub, sub_term, sub_preset in tables:
        lines += ["", f"[{sub_path}]"]
        _table(sub, sub_path, sub_term, lines, sub_preset)


def _term_parameters(registry: Registry, term_name: str, params: dict[str, Any], lines: list[str]) -> None:
    term = registry.get(term_name)
    for name, parameter in keyword_parameters(term).items():
        hint = resolve_annotation(term, parameter)
        default = parameter.default if parameter.default is not inspect.Parameter.empty else _REQUIRED
        if name in params:
            lines.append(_line(name, params[name], hint, default, params))
        else:
            lines.append("# " + _line(name, default, hint, default, params) + " (the default applies)")


_REGISTRIES = {"rewards": REWARDS, "terminations": TERMINATIONS, "terms": OBSERVATIONS}  # tables of terms
_REQUIRED = object()


def _default(field: dataclasses.Field) -> Any:
    if field.default is not dataclasses.MISSING:
        return field.default
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return _REQUIRED


def _line(key: str, value: Any, hint: Any, default: Any, siblings: dict[str, Any]) -> str:
    valid = range_of(hint)
    rule = f", {valid.describe(siblings)}" if valid is not None else ""
    default_text = "required" if default is _REQUIRED else f"default {_value(default)}"
    return f"{_key(key)} = {_value(value)}  # {type_name(hint)}{rule}; {default_text}"


def type_name(hint: Any) -> str:
    """A type as a task file's author reads it: `float`, `[int, int]`, `list of float`, `"a" | "b"`."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin is typing.Annotated:
        return type_name(args[0])
    if origin is typing.Literal:
        return " | ".join(json.dumps(a) for a in args)
    if origin is tuple:
        if args[-1] is Ellipsis:
            return f"list of {type_name(args[0])}"
        return "[" + ", ".join(type_name(a) for a in args) + "]"
    if origin is dict:
        return f"table of {type_name(args[1])}"
    if origin in (typing.Union, types.UnionType):
        return " or ".join(type_name(a) for a in args if a is not type(None))
    if hint is Path:
        return "path"
    if hint is Any:
        return "any"
    return getattr(hint, "__name__", str(hint))


def _value(value: Any) -> str:
    """`value` in TOML."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str | Path):
        return json.dumps(str(value), ensure_ascii=False)
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return (
            "{ " + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in value.items()) + " }" if value else "{}"
        )
    raise TypeError(f"no TOML for {value!r}")  # a config field of a new kind: teach `_value` it


def _key(key: str) -> str:
    return key if _BARE_KEY.fullmatch(key) else json.dumps(key)


def _join(path: str, *keys: str) -> str:
    """The dotted TOML path of `keys` under the table at `path` (already TOML)."""
    return ".".join([path] * bool(path) + [_key(k) for k in keys])
