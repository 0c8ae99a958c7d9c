"""Shared env fixtures of tests/env."""

from __future__ import annotations

import pytest

from locomotion.config import load_task
from locomotion.env.env import LocomotionEnv


@pytest.fixture(scope="module")
def go1_env() -> LocomotionEnv:
    """go1-flat with 4 envs on the CPU, one per test module (a test that changes it resets it)."""
    return LocomotionEnv(load_task("go1-flat"), 4, device="cpu")
