"""Registries of named terms, and their resolution against a task's parameters.

A term is a pure function `(env, *, params) -> Tensor`, or, when it keeps state across steps, a
small class built as `Term(env, *, params)`, called as `term(env)`, with `reset(mask)`. Parameters
are keyword-only and annotated; a task's parameters are checked against them when the env is built.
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

    def check(self, name: str, params: Mapping[str, Any], where: str) -> tuple[Callable, dict[str, Any]]:
        """The term `name` and its checked, converted `params` (no env needed)."""
        if name not in self._terms:
            raise unknown_name(f"{self.kind} term", name, self._terms)
        term = self._terms[name]
        return term, check_params(term, params, where)

    def build(self, name: str, params: Mapping[str, Any], env: Any, where: str) -> TermFn:
        """The term `name` bound to its checked `params`, ready to call as `term(env)`."""
        term, kwargs = self.check(name, params, where)
        if isinstance(term, type):  # a stateful term: its instances hold the state and are called
            return cast(TermFn, term(env, **kwargs))
        return lambda env: term(env, **kwargs)


def check_params(term: Callable, params: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Check `params` against the term's keyword-only parameters; return them converted."""
    signature = inspect.signature(term.__init__ if inspect.isclass(term) else term)
    accepted = {p.name: p for p in signature.parameters.values() if p.kind is inspect.Parameter.KEYWORD_ONLY}
    for key in params:
        if key not in accepted:
            raise unknown_name("parameter", f"{where}.{key}", [f"{where}.{k}" for k in accepted])
    kwargs = {}
    for name, parameter in accepted.items():
        if name in params:
            annotation = parameter.annotation
            if isinstance(annotation, str):  # postponed annotations: simple builtins and generics
                annotation = eval(annotation, vars(inspect.getmodule(term)))
            kwargs[name] = convert(annotation, params[name], f"{where}.{name}")
        elif parameter.default is inspect.Parameter.empty:
            raise UserInputError(f"Missing parameter {where}.{name}")
    return kwargs
