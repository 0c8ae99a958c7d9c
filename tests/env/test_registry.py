"""A registry of terms: names, lookup with a suggestion, parameters checked, plain and stateful terms."""

from __future__ import annotations

from typing import Annotated

import pytest
import torch

from locomotion.env.registry import Registry
from locomotion.errors import UserInputError
from locomotion.ranges import POSITIVE


def scaled(env, *, scale: Annotated[float, POSITIVE] = 1.0):
    return env * scale


class Counter:
    """A stateful term: counts its calls."""

    def __init__(self, env, *, start: int = 0):
        self.calls = start

    def __call__(self, env):
        self.calls += 1
        return torch.tensor(float(self.calls))


@pytest.fixture
def bonus() -> Registry:
    """A registry of its own, made inside each test (so mutation testing sees it made)."""
    registry = Registry("bonus")
    for term in (scaled, Counter):
        assert registry.register(term) is term
    return registry


def test_terms_are_listed_sorted_and_looked_up_by_name(bonus):
    assert bonus.names() == ["Counter", "scaled"]
    assert bonus.get("scaled") is scaled
    with pytest.raises(UserInputError, match=r"^Unknown bonus term 'scaledd'. Did you mean 'scaled'\?"):
        bonus.get("scaledd")


def test_a_built_term_has_its_checked_parameters_bound(bonus):
    term = bonus.build("scaled", {"scale": 3}, None, "bonus.scaled")
    torch.testing.assert_close(term(torch.tensor(2.0)), torch.tensor(6.0))
    term_fn, params = bonus.check("scaled", {"scale": 3}, "bonus.scaled")
    assert term_fn is scaled and params == {"scale": 3.0} and type(params["scale"]) is float
    with pytest.raises(UserInputError, match=r"bonus.scaled.scale must be > 0, got -1.0"):
        bonus.build("scaled", {"scale": -1}, None, "bonus.scaled")


def test_a_stateful_term_is_built_once_and_keeps_its_state_between_calls(bonus):
    term = bonus.build("Counter", {"start": 5}, None, "bonus.Counter")
    assert [term(None).item() for _ in range(2)] == [6.0, 7.0]
