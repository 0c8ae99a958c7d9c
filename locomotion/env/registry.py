"""Registries of named terms, and their resolution against a task's parameters.

A term is a pure function `(env, *, params) -> Tensor`, or, when it keeps state across steps, a
small class built as `Term(env, *, params)`, called as `term(env)`, with `reset(mask)`. Parameters
are keyword-only and annotated, numeric ones with their valid range (`Annotated[float, POSITIVE]`,
see `locomotion/ranges.py`); a task's parameters are checked against them, types and ranges, by
`check_terms` before a run directory is made and again when the env is built.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, cast

import torch

from locomotion.checked_dataclasses import check_params
from locomotion.errors import unknown_name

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
