"""README's "Extending" recipes, followed: a new reward term, a new terrain type and the algorithm
registry's promises. (The robot recipe is `tests/cli/test_custom_robot.py`, with `tests/robots/quad`.)"""

from __future__ import annotations

import dataclasses
import inspect
import typing
from typing import Annotated

import numpy as np
import pytest
import torch

from locomotion.algos import ALGORITHMS, Implementation, algorithm
from locomotion.config import AlgoConfig, load_task
from locomotion.env.env import LocomotionEnv
from locomotion.env.rewards import REWARDS
from locomotion.errors import UserInputError
from locomotion.ranges import FINITE, NON_NEGATIVE
from locomotion.terrain.grid import generate
from locomotion.terrain.tiles import TILE_TYPES, register


@pytest.fixture
def base_height_reward():
    """Recipe step 1: a term in rewards.py's registry (registered here for this test only)."""

    def base_z_above(env, *, offset: Annotated[float, FINITE] = 0.0) -> torch.Tensor:
        """z_base − offset."""
        return env.state.base_pos[:, 2] - offset

    assert "base_z_above" not in REWARDS.names()
    REWARDS.register(base_z_above)
    yield "base_z_above"
    del REWARDS._terms["base_z_above"]


def test_a_new_reward_term_is_a_function_and_its_task_table(base_height_reward):
    # step 2: its table in the task, weight and parameters
    task = load_task("go1-flat", (f"rewards.{base_height_reward}={{ weight = 2.0, offset = 0.1 }}",))
    env = LocomotionEnv(task, num_envs=2, device="cpu", seed=0)
    env.step(torch.zeros(2, env.num_actions))
    column = env.rewards.names.index(base_height_reward)
    expected = 2.0 * env.step_dt * (env.state.base_pos[:, 2] - 0.1)  # weight · term · dt
    torch.testing.assert_close(env.rewards.last[:, column], expected)


@pytest.fixture
def ramp_tiles():
    """Recipe step 1: a tile type in tiles.py's registry, its `rise` ramping with the level."""

    def ramp(n, resolution, rng, *, rise: Annotated[float, NON_NEGATIVE]):
        """Heights rising linearly along x by `rise` m over the tile."""
        return np.tile(np.linspace(0.0, rise, n), (n, 1))

    assert "ramp" not in TILE_TYPES
    register(rise=(0.0, 0.4))(ramp)
    yield "ramp"
    del TILE_TYPES["ramp"]


def test_a_new_terrain_type_is_a_tile_function_and_its_share(ramp_tiles):
    # step 2: its share of the grid's columns, in the task's terrain table
    overrides = ("terrain.kind=grid", f"terrain.proportions={{ flat = 1.0, {ramp_tiles} = 1.0 }}")
    cfg = load_task(
        "go1-flat", (*overrides, "terrain.num_levels=3", "terrain.num_cols=2", "terrain.border=0")
    ).terrain
    terrain = generate(cfg)
    assert terrain.column_types == ("flat", ramp_tiles)
    n = round(cfg.tile_size / cfg.resolution)
    rises = [terrain.heights[level * n, 2 * n - 1] for level in range(3)]  # each level's far edge
    np.testing.assert_allclose(rises, [0.0, 0.2, 0.4])  # easiest to hardest, linear in the level
    assert not terrain.heights[:, :n].any()


def test_every_algorithm_has_its_settings_table_and_a_class_that_play_and_train_can_ask():
    assert set(ALGORITHMS) == {f.name for f in dataclasses.fields(AlgoConfig)}
    task = load_task("go1-flat")
    for name, entry in ALGORITHMS.items():
        assert typing.get_type_hints(AlgoConfig)[name] is entry.settings_type, name
        assert isinstance(entry.settings(task), entry.settings_type), name
        implementation = entry.load()
        for method in ("check", "play_actor"):
            asked = inspect.signature(getattr(Implementation, method)).parameters
            given = inspect.signature(getattr(implementation, method)).parameters
            assert list(given) == [p for p in asked if p != "cls"], (name, method)


def test_an_algorithm_is_looked_up_by_name_and_an_unknown_name_is_one_line_naming_the_valid_ones():
    assert algorithm("td3") is ALGORITHMS["td3"]
    valid = "['ddpg', 'ppo', 'sac', 'td3']"
    with pytest.raises(UserInputError) as error:
        algorithm("dqn")
    assert str(error.value) == f"Unknown algorithm 'dqn'. Valid algorithms are: {valid}"
    with pytest.raises(UserInputError) as error:
        algorithm("sca", kind="policy type")  # as a policy file's type is checked
    suggestion = "Did you mean 'sac'?"
    assert str(error.value) == f"Unknown policy type 'sca'. {suggestion} Valid policy types are: {valid}"
