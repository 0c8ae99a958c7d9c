"""Registries of named terms, and their resolution against a task's parameters.

A term is a pure function `(env, *, params) -> Tensor`, or, when it keeps state across steps, a
small class built as `Term(env, *, params)`, called as `term(env)`, with `reset(mask)`. Parameters
are keyword-only and annotated, numeric ones with their valid range (`Annotated[float, POSITIVE]`,
see `locomotion/ranges.py`); a task's parameters are checked against them, types and ranges, by
`check_terms` before a run directory is made and again when the env is built.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping
from typing import Any, cast

import torch

from locomotion.errors import UserInputError, unknown_name
from locomotion.typed import convert

TermFn = Callable[[Any], torch.Tensor]


class Registry:
    """Terms of one kind (reward, observation, termination), by name."""

    def __init__(self, kind: str):
        self.kind = kind
        self._terms: dict[str, Callable[..., Any]] = {}

    def register(self, term: Callable) -> Callable:
        self._terms[term.__name__] = term
        return term

    def names(self) -> list[str]:
        return sorted(self._terms)

    def get(self, name: str) -> Callable:
        """The term `name` (a function or a stateful term's class)."""
        if name not in self._terms:
            raise unknown_name(f"{self.kind} term", name, self._terms)
        return self._terms[name]

    def check(self, name: str, params: Mapping[str, Any], where: str) -> tuple[Callable, dict[str, Any]]:
        """The term `name` and its checked, converted `params` (no env needed)."""
        term = self.get(name)
        return term, check_params(term, params, where)

    def build(self, name: str, params: Mapping[str, Any], env: Any, where: str) -> TermFn:
        """The term `name` bound to its checked `params`, ready to call as `term(env)`."""
        term, kwargs = self.check(name, params, where)
        if isinstance(term, type):  # a stateful term: its instances hold the state and are called
            return cast(TermFn, term(env, **kwargs))
        return lambda env: term(env, **kwargs)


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
    kwargs = {}
    for name, parameter in accepted.items():
        if name in params:
            kwargs[name] = convert(resolve_annotation(term, parameter), params[name], f"{where}.{name}")
        elif parameter.default is inspect.Parameter.empty:
            raise UserInputError(f"Missing parameter {where}.{name}")
    return kwargs
