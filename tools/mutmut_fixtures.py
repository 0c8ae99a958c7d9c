"""A pytest plugin for tools/mutation.sh: credit every test with what its shared fixtures ran.

mutmut maps each test to the functions it runs by collecting the calls made up to the test's
teardown. A module- or session-scoped fixture is set up once, inside the first test that needs it,
so its calls were credited to that test alone, and a mutant in them was run against that one test
(the terrain grid built once for tests/terrain/test_geometry.py: its mutants "survived" tests that
fail on them). This plugin keeps the calls each fixture's setup made and adds them to every test
that uses the fixture. Fixtures are told apart by name only, so two of one name in different modules
share their calls: a test may be run for a mutant it cannot reach (slower), never the other way.
tools/mutation_prepare.py loads it with `-p`.
"""

from __future__ import annotations

from collections.abc import Generator

import pytest
from mutmut.state import state

_calls_by_fixture: dict[str, set[str]] = {}


@pytest.hookimpl(hookwrapper=True)
def pytest_fixture_setup(fixturedef: pytest.FixtureDef, request: pytest.FixtureRequest) -> Generator:
    calls = state()._stats  # the mutated functions called since the last teardown
    earlier = set(calls)
    calls.clear()
    yield
    _calls_by_fixture.setdefault(fixturedef.argname, set()).update(calls)
    calls.update(earlier)


@pytest.hookimpl(tryfirst=True)  # before mutmut's own teardown hook reads the calls
def pytest_runtest_teardown(item: pytest.Item) -> None:
    for name in item.fixturenames:
        state()._stats.update(_calls_by_fixture.get(name, ()))
