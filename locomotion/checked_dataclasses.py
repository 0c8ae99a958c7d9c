"""Build frozen dataclasses from parsed TOML or JSON, checking every key, type and range; `to_dict`
turns them back into plain dicts.

One mechanism serves robot descriptors and task files alike: an unknown key, a missing key, a
wrongly typed value, a non-finite float or a value outside the `Range` declared beside its type
(`Annotated[float, POSITIVE]`, see `locomotion/ranges.py`) raises `UserInputError` naming the
dotted path of the bad entry.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import tomllib
import types
import typing
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

from locomotion.errors import UserInputError, unknown_name
from locomotion.ranges import range_of

T = TypeVar("T")

# Field metadata marking a `dict[str, Any]` field that collects the table's other keys, e.g. a
# term's parameters beside its weight. The term registry checks those against the term's signature.
REST = "rest_of_table"
# Field metadata marking a field that the loader sets (e.g. the file a descriptor was read from): it is
# no key of the file, and `to_dict` leaves it out.
LOADED = "set_by_the_loader"


def read_toml(path: Path) -> dict[str, Any]:
    """Parse a TOML file; a syntax error names the file and the line."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise UserInputError(f"File not found: {path}") from None
    except tomllib.TOMLDecodeError as e:
        raise UserInputError(f"Bad TOML in {path}: {e}") from None


def build(cls: type[T], data: Any, where: str) -> T:
    """Build dataclass `cls` from `data`; `where` is the dotted path used in error messages."""
    return convert(cls, data, where)


def to_dict(config: Any) -> Any:
    """The inverse of `build`: plain dicts, lists and scalars, ready for JSON or TOML."""
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        out: dict[str, Any] = {}
        for f in dataclasses.fields(config):
            if f.metadata.get(LOADED):
                continue
            value = to_dict(getattr(config, f.name))
            if f.metadata.get(REST):
                out.update(value)
            else:
                out[f.name] = value
        return out
    if isinstance(config, dict):
        return {k: to_dict(v) for k, v in config.items()}
    if isinstance(config, list | tuple):
        return [to_dict(v) for v in config]
    if isinstance(config, Path):
        return str(config)
    return config


def convert(tp: Any, value: Any, where: str) -> Any:
    """Check `value` against the type annotation `tp` and convert it (lists to tuples, int to float)."""
    origin = typing.get_origin(tp)
    if tp is Any:
        return value
    if origin is typing.Annotated:
        value = convert(typing.get_args(tp)[0], value, where)
        valid = range_of(tp)
        if valid is not None and not valid.siblings():  # bounds naming other fields: once the table is built
            valid.check(value, where)
        return value
    if dataclasses.is_dataclass(tp):
        return _build_dataclass(tp, value, where, None)
    if origin is typing.Literal:
        if value not in typing.get_args(tp):
            raise UserInputError(f"{where}: {value!r} is not one of {list(typing.get_args(tp))}")
        return value
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(tp)
        if value is None and type(None) in options:
            return None
        (inner,) = [t for t in options if t is not type(None)]
        return convert(inner, value, where)
    if origin is tuple:
        args = typing.get_args(tp)
        _expect(isinstance(value, list | tuple), "a list", value, where)
        if args[-1] is not Ellipsis:  # fixed length, e.g. tuple[float, float] for a range
            _expect(len(value) == len(args), f"a list of {len(args)}", value, where)
        item_types = [args[0]] * len(value) if args[-1] is Ellipsis else args
        return tuple(
            convert(t, v, f"{where}[{i}]") for i, (t, v) in enumerate(zip(item_types, value, strict=True))
        )
    if origin is dict:
        _, value_type = typing.get_args(tp)
        _expect(isinstance(value, Mapping), "a table", value, where)
        return {str(k): convert(value_type, v, f"{where}.{k}") for k, v in value.items()}
    if tp is float:
        _expect(isinstance(value, int | float) and not isinstance(value, bool), "a number", value, where)
        _expect(math.isfinite(value), "a finite number", value, where)
        return float(value)
    if tp is int:
        _expect(isinstance(value, int) and not isinstance(value, bool), "an integer", value, where)
        return value
    if tp is bool:
        _expect(isinstance(value, bool), "true or false", value, where)
        return value
    if tp is str:
        _expect(isinstance(value, str), "a string", value, where)
        return value
    if tp is Path:
        _expect(isinstance(value, str | Path), "a path string", value, where)
        return Path(value)
    raise TypeError(f"{where}: unsupported field type {tp!r}")  # a bug in a config class, not user input


def _build_dataclass(cls: Any, value: Any, where: str, preset: Any) -> Any:
    """`cls` from the table `value`; keys it leaves out take `preset`'s values (an instance of `cls`,
    the field's default), else the class's defaults."""
    _expect(isinstance(value, Mapping), "a table", value, where)
    hints = typing.get_type_hints(cls, include_extras=True)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init and not f.metadata.get(LOADED)}
    rest = next((f.name for f in fields.values() if f.metadata.get(REST)), None)
    kwargs: dict[str, Any] = {}
    for key in value:
        if key in fields and key != rest:
            continue
        if rest is None:
            raise unknown_name(
                "key", f"{where}.{key}" if where else key, [f"{where}.{k}" if where else k for k in fields]
            )
        kwargs.setdefault(rest, {})[key] = value[key]
    for name, field in fields.items():
        if name == rest:
            continue
        path = f"{where}.{name}" if where else name
        if name in value and dataclasses.is_dataclass(field.default):  # a table with a preset
            kwargs[name] = _build_dataclass(hints[name], value[name], path, field.default)
        elif name in value:
            kwargs[name] = convert(hints[name], value[name], path)
        elif preset is not None:
            kwargs[name] = getattr(preset, name)
        elif field.default is dataclasses.MISSING and field.default_factory is dataclasses.MISSING:
            raise UserInputError(f"Missing key {path!r}")
    built = cls(**kwargs)
    values = {name: getattr(built, name) for name in fields}
    for name in fields:  # the relations between fields, now that every field has its value
        valid = range_of(hints[name])
        if valid is not None and valid.siblings():
            valid.check(values[name], f"{where}.{name}" if where else name, values)
    return built


def _expect(ok: bool, expected: str, value: Any, where: str) -> None:
    if not ok:
        raise UserInputError(f"{where}: expected {expected}, got {value!r} ({type(value).__name__})")


def resolve_annotation(term: Callable, parameter: inspect.Parameter) -> Any:
    """A parameter's annotation as a type: postponed annotations (strings) are evaluated in the
    term's module, which imports what they name (builtins, generics, `Annotated` and ranges)."""
    annotation = parameter.annotation
    if isinstance(annotation, str):
        annotation = eval(annotation, vars(inspect.getmodule(term)))
    return annotation


def keyword_parameters(term: Callable) -> dict[str, inspect.Parameter]:
    """A term's keyword-only parameters (a stateful term's are those of its `__init__`)."""
    signature = inspect.signature(term.__init__ if inspect.isclass(term) else term)
    return {p.name: p for p in signature.parameters.values() if p.kind is inspect.Parameter.KEYWORD_ONLY}


def check_params(term: Callable, params: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Check `params` against the term's keyword-only parameters; return them converted."""
    accepted = keyword_parameters(term)
    for key in params:
        if key not in accepted:
            raise unknown_name("parameter", f"{where}.{key}", [f"{where}.{k}" for k in accepted])
    kwargs = {
        name: convert(resolve_annotation(term, parameter), params[name], f"{where}.{name}")
        for name, parameter in accepted.items()
        if name in params
    }
    for name, parameter in accepted.items():  # after the values given, so that a bad one is named first
        if name not in params and parameter.default is inspect.Parameter.empty:
            raise UserInputError(f"Missing parameter {where}.{name}")
    return kwargs
