"""`eval --terrain TYPE:PARAM=VALUE,...`, run as a user runs it: held-out terrains and bad specs."""

from __future__ import annotations

import json

import pytest

from locomotion.config import TerrainConfig
from locomotion.errors import UserInputError
from locomotion.policy import bundled_policy
from locomotion.terrain.held_out import held_out_terrain
from tests.cli.test_errors import assert_one_line_error
from tests.conftest import run_cli


def test_held_out_terrains_report_success_falls_and_distance(tmp_path):
    out = tmp_path / "held-out.json"
    specs = ["slope_up:degrees=0", "stepping_stones:gap=0.25,stone=1.0"]
    result = run_cli(
        "eval",
        "go1-flat",
        *("--terrain", specs[0], "--terrain", specs[1]),
        *("--num-envs", "2", "--device", "cpu", "--json", out),
        *("--set", "eval.terrain_duration_s=1.0"),
    )
    assert result.returncode == 0, result.stderr
    rows = json.loads(out.read_text())
    assert [r["terrain"] for r in rows] == specs
    # the parameters not given keep the level table's easiest values
    assert [r["params"] for r in rows] == [{"degrees": 0.0}, {"stone": 1.0, "gap": 0.25}]
    # a 0° slope is flat ground, where the bundled policy walks 0.6 m/s for 1 s: more than half of it
    assert rows[0]["success_rate"] == 1.0 and rows[0]["fall_rate"] == 0.0 and rows[0]["distance_m"] > 0.3
    assert 0.0 <= rows[1]["success_rate"] <= 1.0
    lines = result.stdout.splitlines()
    assert "success  falls  distance m" in lines[1]
    assert lines[2].split()[:3] == [specs[0], "1.00", "0.00"]


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        (
            "stair:step_height=0.1",
            "--terrain 'stair:step_height=0.1': Unknown terrain type 'stair'. Did you mean 'stairs_up'?",
        ),
        (
            "stairs_up:riser=0.1",
            "--terrain 'stairs_up:riser=0.1': Unknown parameter 'stairs_up.riser'. Did you mean 'stairs_up.",
        ),
        (
            "stairs_up:step_height=high",
            "--terrain 'stairs_up:step_height=high': step_height='high' is not a number",
        ),
    ],
)
def test_a_bad_spec_is_one_line_naming_it(spec, message):
    result = run_cli("eval", "go1-flat", "--checkpoint", bundled_policy("go1-flat"), "--terrain", spec)
    assert_one_line_error(result, "eval", message)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("stairs_up:step_height", "--terrain 'stairs_up:step_height': 'step_height' is not PARAM=VALUE"),
        (
            "slope_up:degrees=90",
            "--terrain 'slope_up:degrees=90': slope_up.degrees must be in [0, 90), got 90.0",
        ),
        (
            "stepping_stones:gap=0.05",
            "--terrain 'stepping_stones:gap=0.05': stepping_stones gap 0.05 m is less than 2 samples",
        ),
        # a second ':' or '=' belongs to the value, which is then no number
        (
            "stairs_up:step_height=0.1:2",
            "--terrain 'stairs_up:step_height=0.1:2': step_height='0.1:2' is not",
        ),
        (
            "stairs_up:step_height=0.1=2",
            "--terrain 'stairs_up:step_height=0.1=2': step_height='0.1=2' is not",
        ),
    ],
)
def test_specs_malformed_out_of_range_or_beyond_the_heightfield_are_refused(spec, message):
    with pytest.raises(UserInputError) as error:
        held_out_terrain(TerrainConfig(kind="grid"), spec)
    assert message in str(error.value)


def test_a_spec_fixes_its_parameters_and_keeps_the_task_s_other_ranges():
    task = TerrainConfig(kind="grid", level_ranges={"stairs_up": {"step_height": (0.0, 0.1)}, "wave": {}})
    terrain = held_out_terrain(task, "stairs_up:step_width=0.5")
    assert (terrain.num_levels, terrain.num_cols, terrain.proportions) == (1, 1, {"stairs_up": 1.0})
    assert terrain.level_ranges == {
        "stairs_up": {"step_height": (0.0, 0.1), "step_width": (0.5, 0.5)},
        "wave": {},
    }
    # a flat task's plane becomes a grid; every parameter given is fixed
    stones = held_out_terrain(TerrainConfig(kind="plane"), "stepping_stones:gap=0.25, stone=1.0")
    assert stones.kind == "grid"
    assert stones.level_ranges == {"stepping_stones": {"gap": (0.25, 0.25), "stone": (1.0, 1.0)}}
