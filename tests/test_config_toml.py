"""`locomotion config`: the resolved task as TOML that loads back to the same task, every key
annotated with its type, range and default."""

from __future__ import annotations

import tomllib

import pytest

from locomotion.config import bundled_tasks, config_from_dict, load_task
from locomotion.config_toml import annotated_toml
from tests.conftest import run_cli


@pytest.mark.parametrize("name", sorted(bundled_tasks()))
def test_the_toml_loads_back_to_the_same_task(name):
    task = load_task(name)
    assert config_from_dict(tomllib.loads(annotated_toml(task))) == task


def test_config_prints_overrides_types_ranges_and_defaults():
    result = run_cli("config", "go1-flat", "--set", "sim.dt=0.004")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert "dt = 0.004  # float, > 0; default 0.005" in lines
    assert "action_delay = [0, 0]  # [int, int], [lo, hi] with 0 <= lo <= hi; default [0, 0]" in lines
    assert "warmup_s = 1.0  # float, in [0, duration_s = 10.0); default 1.0" in lines
    assert 'kind = "plane"  # "plane" | "grid"; default "plane"' in lines
    # a term's parameters: those set, and the others as comments with their defaults
    assert "threshold = 0.5  # float, >= 0; default 0.4" in lines
    assert "# command_threshold = 0.1  # float, >= 0; default 0.1 (the default applies)" in lines
    assert "weight = 1.5  # float, finite; required" in lines
    assert config_from_dict(tomllib.loads(result.stdout)) == load_task("go1-flat", ("sim.dt=0.004",))


def test_a_preset_tables_defaults_are_the_presets():
    """[algo.ddpg] is TD3's table with its three changes off: a key left out keeps the preset's value."""
    text = annotated_toml(load_task("go1-flat"))
    ddpg = text.split("[algo.ddpg]")[1].split("\n[")[0].splitlines()
    assert "twin_critics = false  # bool; default false" in ddpg
    assert "policy_delay = 1  # int, >= 1; default 1" in ddpg
    td3 = text.split("[algo.td3]")[1].split("\n[")[0].splitlines()
    assert "policy_delay = 2  # int, >= 1; default 2" in td3


@pytest.mark.parametrize(
    ("words", "message"),
    [
        (["config", "go1-flat", "--set", "sim.dt=0"], "sim.dt must be > 0, got 0.0"),
        (["config", "go1-flat", "--set", "sim.dtt=1"], "Unknown key 'sim.dtt'"),
        (["config", "go1-flatt"], "Unknown task 'go1-flatt'"),
        (["config", "go1-flat", "--set", "rewards.feet_air_time.thresh=1"], "feet_air_time.thresh"),
        (
            ["config", "go1-rough", "--set", "terrain.level_ranges={stairs_up={step_hight=[0, 0.1]}}"],
            "Unknown parameter 'terrain.level_ranges.stairs_up.step_hight'",
        ),
    ],
)
def test_bad_config_input_is_one_line(words, message):
    result = run_cli(*words)
    assert result.returncode == 2 and result.stdout == ""
    assert len(result.stderr.strip().splitlines()) == 1 and message in result.stderr, result.stderr
