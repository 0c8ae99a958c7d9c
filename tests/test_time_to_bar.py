"""locomotion/time_to_bar.py: which checkpoints are evaluated to find the first that meets a bar, and
the summary over seeds; its tools' command lines: tools/race_to_bar.py's checks of its arguments and
tools/metric_series.py's table."""

import re
import runpy
import subprocess
import sys
from pathlib import Path

import pytest

from locomotion.bar import Bar, parse_bar
from locomotion.errors import UserInputError
from locomotion.time_to_bar import (
    eval_curve,
    evaluated_indices,
    every_kth,
    holds_after_first,
    over_seeds,
    to_bar,
)


def search(count: int, every: int, first_meeting: int | None) -> tuple[list[int], list[int]]:
    asked: list[int] = []

    def meets(index: int) -> bool:
        asked.append(index)
        return first_meeting is not None and index >= first_meeting

    return evaluated_indices(count, every, meets), asked


def test_the_skipped_checkpoints_before_the_first_meeting_are_searched_until_one_meets():
    # coarse: 0 3 6 9 (and the last, 10); 6 meets, so 4 then 5 are asked; 5 meets and ends the search
    indices, asked = search(11, 3, first_meeting=5)
    assert asked == [0, 3, 6, 9, 10, 4, 5]
    assert indices == [0, 3, 4, 5, 6, 9, 10]


def test_no_refinement_when_every_checkpoint_is_evaluated_or_none_meets():
    assert search(5, 1, first_meeting=2)[1] == [0, 1, 2, 3, 4]
    assert search(7, 3, first_meeting=None)[1] == [0, 3, 6]
    assert search(7, 3, first_meeting=0)[1] == [0, 3, 6]


def test_the_last_checkpoint_is_always_evaluated():
    assert search(8, 3, first_meeting=None)[0] == [0, 3, 6, 7]


TOOLS = Path(__file__).parents[1] / "tools"


def run_tool(monkeypatch, name: str, *argv: str) -> int:
    """`python tools/NAME ARGV`, run in this process (its imports are loaded already): the exit code,
    as the interpreter makes it of a SystemExit. Starting a subprocess (a training run) fails the test."""

    def no_subprocess(*args, **kwargs):
        raise AssertionError(f"{name} started {args[0]}")

    monkeypatch.setattr(sys, "argv", [str(TOOLS / name), *argv])
    monkeypatch.setattr(subprocess, "run", no_subprocess)
    try:
        runpy.run_path(str(TOOLS / name), run_name="__main__")
    except SystemExit as exit_:
        if exit_.code is None or isinstance(exit_.code, int):
            return exit_.code or 0
        print(exit_.code, file=sys.stderr)
        return 1
    return 0


@pytest.mark.parametrize(
    "argv, message",
    [
        (["go1-flat", "dqn:1"], "'dqn:1': the algorithm must be one of"),
        (["go1-flat", "ppo:0"], "give ALGO:MINUTES with MINUTES > 0"),
        (["go1-flat", "ppo:1", "--out", "{file}"], "is a file, not a directory"),
        (["no-such-task", "ppo:1"], "no-such-task"),
    ],
)
def test_race_to_bar_refuses_bad_input_before_training(argv, message, tmp_path, monkeypatch, capsys):
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    argv = [arg.format(file=a_file) for arg in argv]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "race")]
    assert run_tool(monkeypatch, "race_to_bar.py", *argv) == 2
    assert message in capsys.readouterr().err.strip().splitlines()[-1]
    assert sorted(path.name for path in tmp_path.iterdir()) == ["a_file"]  # nothing trained


def test_metric_series_tabulates_a_run_and_says_when_it_peaked_and_reached_a_value(
    tmp_path, monkeypatch, capsys
):
    (tmp_path / "config.json").write_text("{}")
    rows = [(0, 0.0, 2.0), (1, 50.0, 0.5), (2, 70.0, 4.0), (3, 130.0, 6.5), (4, 150.0, 6.0)]
    (tmp_path / "metrics.csv").write_text(
        "iteration,wall_time_s,tag,value\n" + "".join(f"{i},{s},level,{v}\n" for i, s, v in rows)
    )
    assert run_tool(monkeypatch, "metric_series.py", str(tmp_path), "level", "--at-least", "6") == 0
    lines = capsys.readouterr().out.splitlines()
    # a row at the first iteration past each minute (60 s default), and the last
    assert lines[2:5] == ["| 0.00 | 0 | 2.000 |", "| 1.17 | 2 | 4.000 |", "| 2.17 | 3 | 6.500 |"]
    assert lines[5] == "| 2.50 | 4 | 6.000 |"
    assert lines[6:] == ["max 6.500 at 2.17 min (iteration 3)", "first reached 6.0 at 2.17 min (iteration 3)"]


def test_a_bar_is_held_only_if_every_later_checkpoint_meets_it():
    def rows(*bars):
        return [{"iteration": 10 * i, "bar": bar} for i, bar in enumerate(bars)]

    assert holds_after_first(rows(False, True, True)) is True
    assert holds_after_first(rows(False, True, False, True)) is False
    assert holds_after_first(rows(False, False)) is None
    seeds = [
        {"minutes_to_bar": 0.8, "iteration_to_bar": 40, "holds_after": True},
        {"minutes_to_bar": 1.4, "iteration_to_bar": 70, "holds_after": False},
        {"minutes_to_bar": 1.0, "iteration_to_bar": 50, "holds_after": True},
    ]
    assert over_seeds(seeds) == {
        "seeds": 3,
        "median_minutes_to_bar": 1.0,
        "worst_minutes_to_bar": 1.4,
        "median_iterations_to_bar": 50,
        "worst_iterations_to_bar": 70,
        "every_seed_holds": False,
    }
    seeds[1] |= {"minutes_to_bar": None, "iteration_to_bar": None, "holds_after": None}  # never met it
    assert over_seeds(seeds)["worst_minutes_to_bar"] == "not met"
    assert over_seeds(seeds)["median_minutes_to_bar"] == 1.0
    assert over_seeds(seeds)["worst_iterations_to_bar"] == "not met"


def test_a_runs_time_to_the_bar_is_its_first_checkpoint_meeting_it():
    bars = (False, True, False, True)
    rows = [{"iteration": 10 * i, "minutes": 0.4 * i, "bar": bar} for i, bar in enumerate(bars)]
    # the first meeting it, not the last; lost at iteration 20
    assert to_bar(rows) == {"minutes_to_bar": 0.4, "iteration_to_bar": 10, "holds_after": False}
    assert to_bar(rows[:1]) == {"minutes_to_bar": None, "iteration_to_bar": None, "holds_after": None}


def test_a_bar_is_lin_yaw_and_falls():
    assert parse_bar("0.15,0.2,0.02") == Bar(0.15, 0.2, 0.02)


@pytest.mark.parametrize(
    ("text", "named"),
    [
        ("0.15,0.2", "--bar expects LIN,YAW,FALLS"),
        ("0.15,x,0.02", "got '0.15,x,0.02'"),
        ("0.1,-0.2,0.02", "--bar 0.1,-0.2,0.02: YAW -0.2 must be in [0, inf]"),
        ("0.1,0.2,1.5", "FALLS 1.5 must be in [0, 1]"),
        ("nan,0.2,0.02", "LIN nan must be"),
    ],
)
def test_a_bad_bar_is_one_line_naming_the_bad_limit(text, named):
    with pytest.raises(UserInputError, match=re.escape(named)):
        parse_bar(text)


def test_every_kth_checkpoint_and_the_last():
    assert every_kth(5, 2) == [0, 2, 4]
    assert every_kth(5, 3) == [0, 3, 4]
    assert every_kth(1, 4) == [0]


def test_a_run_without_checkpoints_is_one_line(tmp_path):
    (tmp_path / "config.json").write_text("{}")
    (tmp_path / "metrics.csv").write_text("iteration,wall_time_s,tag,value\n")
    with pytest.raises(UserInputError, match=r"holds no checkpoint \(model_\*\.pt\) to evaluate$"):
        eval_curve(tmp_path, Bar(0.15, 0.2, 0.02))
