"""Task files: loading, --set overrides, and the errors for bad input."""

from __future__ import annotations

import json

import pytest

from locomotion.config import bundled_tasks, config_from_dict, for_play, load_task, read_config, save_config
from locomotion.errors import UserInputError


def test_bundled_tasks_load():
    assert {"go1-flat", "g1-flat"} <= set(bundled_tasks())
    task = load_task("go1-flat")
    assert task.robot == "go1"
    assert task.policy_dt == pytest.approx(0.02)
    assert task.max_episode_steps == 1000
    assert task.rewards["track_lin_vel_xy"].params == {"std": 0.5}


def test_overrides_reach_any_field():
    task = load_task(
        "go1-flat",
        (
            "rewards.feet_air_time.weight=0.5",
            "commands.heading=true",
            "commands.lin_vel_x=[-2.0, 2.0]",
            "randomization.friction=[0.5, 0.6]",
            "observations.policy.terms.joint_vel.scale=0.1",
        ),
    )
    assert task.rewards["feet_air_time"].weight == 0.5
    assert task.commands.heading is True
    assert task.commands.lin_vel_x == (-2.0, 2.0)
    assert task.randomization.friction == (0.5, 0.6)
    assert task.observations["policy"].terms["joint_vel"].scale == 0.1


def test_unknown_key_suggests_the_right_one():
    with pytest.raises(
        UserInputError, match=r"Unknown key 'commands.lin_vel_xx'. Did you mean 'commands.lin_vel_x'"
    ):
        load_task("go1-flat", ("commands.lin_vel_xx=[0, 1]",))


def test_wrong_type_names_key_and_value():
    with pytest.raises(UserInputError, match=r"rewards.feet_air_time.weight: expected a number, got 'heavy'"):
        load_task("go1-flat", ("rewards.feet_air_time.weight=heavy",))
    with pytest.raises(UserInputError, match=r"commands.lin_vel_x: expected a list of 2"):
        load_task("go1-flat", ("commands.lin_vel_x=[1.0]",))


def test_spaces_around_an_overrides_equals_sign_are_not_part_of_its_key_or_value():
    task = load_task("go1-flat", ("rewards.feet_air_time.weight = 0.5", "robot = go1"))
    assert task.rewards["feet_air_time"].weight == 0.5 and task.robot == "go1"


def test_malformed_override():
    with pytest.raises(UserInputError, match="--set expects key=value, got 'rewards'"):
        load_task("go1-flat", ("rewards",))


def test_unknown_task_lists_the_bundled_ones():
    with pytest.raises(UserInputError, match=r"Unknown task 'go1-flt'. Did you mean 'go1-flat'"):
        load_task("go1-flt")


def test_bad_toml_names_the_file(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('name = "x"\nrobot = \n')
    with pytest.raises(UserInputError, match=r"Bad TOML in .*mine.toml"):
        load_task(path)


def test_resolved_config_round_trips(tmp_path):
    task = load_task("g1-flat", ("rewards.alive.weight=0.3",))
    save_config(task, tmp_path / "config.json")
    assert read_config(tmp_path / "config.json") == task


@pytest.mark.parametrize("missing", [("braking_time", "one_way_coast"), ("one_way_coast",)])
def test_a_run_from_before_the_braking_time_or_the_one_way_coast_reads_without_them(tmp_path, missing):
    # its config.json lacks them, and its filter trained without them; one from between, with
    # braking_time only, keeps its braking_time
    save_config(load_task("go1-flat", ("safety.enabled=true",)), tmp_path / "config.json")
    raw = json.loads((tmp_path / "config.json").read_text())
    for field in missing:
        raw["safety"].pop(field)
    (tmp_path / "config.json").write_text(json.dumps(raw))
    safety = read_config(tmp_path / "config.json").safety
    assert safety.braking_time == (0.0 if "braking_time" in missing else 0.06)
    assert safety.one_way_coast is False


def test_the_command_curriculum_follows_a_reward_term_of_the_task():
    task = load_task("go1-flat", ("commands.curriculum.enabled=true",))
    assert task.commands.curriculum.reward == "track_lin_vel_xy"  # the default, a term of every bundled task
    with pytest.raises(
        UserInputError,
        match=r"^commands.curriculum.reward: 'track_lin_vel' is not a reward term of this task. "
        r"Did you mean 'track_lin_vel_xy'\? Its reward terms are: \['action_rate', .*\]$",
    ):
        load_task(
            "go1-flat", ("commands.curriculum.enabled=true", "commands.curriculum.reward=track_lin_vel")
        )
    with pytest.raises(
        UserInputError, match=r"^commands.curriculum.reward: 'action_rate' has weight -0.01; the"
    ):
        load_task("go1-flat", ("commands.curriculum.enabled=true", "commands.curriculum.reward=action_rate"))


def test_play_turns_randomization_and_noise_off():
    task = for_play(load_task("go1-flat"))
    assert not task.randomization.enabled and not task.randomization.pushes
    assert not any(group.noise for group in task.observations.values())


def test_a_task_needs_its_terms():
    with pytest.raises(UserInputError, match="Missing key 'rewards'"):
        config_from_dict({"name": "x", "robot": "go1", "observations": {}, "terminations": {}})
