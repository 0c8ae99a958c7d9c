"""The ablation report's table: learning speed (the mean return over training), the safety filter's
intervention rate and the share of targets outside each of its constraints beside the final return
and eval's tracking, from hand-made runs; a finished run of other settings is refused, not reused."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import pytest

from locomotion.ablate import run_ablation, write_report
from locomotion.ablation import DONE, Ablation, check_variants
from locomotion.bar import Bar
from locomotion.errors import UserInputError
from tests.conftest import FAST_PPO, as_cli_settings, run_cli

# per variant and seed: Train/mean_reward at iterations 0..2, Safety/intervention_rate (or none)
RUNS = {
    "true": [([1.0, 2.0, 3.0], [0.2, 0.4, 0.6]), ([3.0, 4.0, 5.0], [0.1, 0.1, 0.1])],
    "false": [([2.0, 2.0, 2.0], None), ([4.0, 4.0, 4.0], None)],
}


def _write_run(
    run_dir: Path, returns: list[float], rates: list[float] | None, error: float, logged: dict | None = None
) -> None:
    """A finished run; `logged`: more tags' values at iterations 0.. ."""
    run_dir.mkdir(parents=True)
    series = {"Train/mean_reward": returns, "Safety/intervention_rate": rates or []} | (logged or {})
    rows = ["iteration,wall_time_s,tag,value"]
    rows += [f"{i},{i},{tag},{v}" for tag, values in series.items() for i, v in enumerate(values)]
    (run_dir / "metrics.csv").write_text("\n".join(rows) + "\n")
    done = {"checkpoint": "model_2.pt", "summary": {"lin_vel_error": error}, "matrix": []}
    (run_dir / DONE).write_text(json.dumps(done))


def test_the_table_shows_learning_speed_intervention_rate_and_the_share_outside_each_constraint(tmp_path):
    ablation = Ablation("go1-flat", "safety.enabled", ("true", "false"), 2, 3, None, tmp_path, "cpu", 8)
    # the filter's runs: the share of targets outside each constraint, per seed
    outside = [
        {"velocity": [0.1, 0.1, 0.1], "position": [0.2, 0.4, 0.6], "effort": [0.0, 0.0, 0.3]},
        {"velocity": [0.3, 0.3], "position": [0.2, 0.2], "effort": [0.1, 0.1]},  # one iteration fewer
    ]
    for value, seeds in RUNS.items():
        for seed, (returns, rates) in enumerate(seeds):
            logged = {f"Safety/outside_{c}": v for c, v in outside[seed].items()} if rates else None
            _write_run(ablation.run_dir(value, seed), returns, rates, 0.1 * (seed + 1), logged)
    report = write_report(ablation).read_text()
    header, _, on, off = (line.rstrip(" |") for line in report.splitlines()[-4:])
    assert header.split(" | ")[1:7] == [
        "final mean return",
        "learning speed",
        "final terrain level",
        "final top-two share",
        "intervention rate",
        "outside velocity / position / effort",
    ]
    # on: final returns 3, 5; speeds mean(1, 2, 3) = 2 and 4; rates mean(.2, .4, .6) = .4 and .1;
    # outside: the mean over seeds of each seed's mean over training (not of all their iterations
    # pooled): velocity mean(.1, .3), position mean(.4, .2), effort mean(.1, .1)
    assert on.split(" | ")[1:8] == [
        "4.000 ± 1.000",
        "3.000 ± 1.000",
        "-",
        "-",
        "0.250 ± 0.150",
        "0.200 / 0.300 / 0.100",
        "0.150 ± 0.050",
    ]
    assert off.split(" | ")[1:8] == ["3.000 ± 1.000", "3.000 ± 1.000", "-", "-", "-", "-", "0.150 ± 0.050"]


def test_an_eval_figure_a_seed_lacks_is_averaged_over_the_seeds_that_have_it(tmp_path):
    """eval gives NaN for a mean over no samples (tracking errors when every robot fell before the
    warm-up ended): the table averages the other seeds and says how many, or shows a dash."""
    ablation = Ablation("go1-flat", "safety.enabled", ("true", "false"), 2, 3, None, tmp_path, "cpu", 8)
    errors = {"true": [float("nan"), 0.3], "false": [float("nan"), float("nan")]}
    for value, seeds in RUNS.items():
        for seed, (returns, rates) in enumerate(seeds):
            _write_run(ablation.run_dir(value, seed), returns, rates, errors[value][seed])
    on, off = (line.rstrip(" |") for line in write_report(ablation).read_text().splitlines()[-2:])
    assert on.split(" | ")[7] == "0.300 (1 of 2 seeds)"
    assert off.split(" | ")[7] == "-"


def test_the_table_shows_each_variants_final_curriculum_level_and_top_two_share(tmp_path):
    ablation = Ablation(
        "go1-rough", "terrain.top_level_restart", ("1.0", "0.0"), 2, 2, None, tmp_path, "cpu", 8
    )
    # per variant and seed: mean level and top-two share at iterations 0, 1 (the table takes the last)
    curricula = {"1.0": [(2, 5), (4, 7)], "0.0": [(3, 8), (1, 9)]}
    for value, finals in curricula.items():
        for seed, (level, top_two) in enumerate(finals):
            logged = {"Curriculum/mean_level": [0.5, level], "Curriculum/top_two_share": [0.0, top_two / 10]}
            _write_run(ablation.run_dir(value, seed), [1.0, 1.0], None, 0.1, logged)
    report = write_report(ablation).read_text()
    restart, stay = (line.split(" | ")[3:5] for line in report.splitlines()[-2:])
    assert restart == ["3.000 ± 1.000", "0.600 ± 0.100"]
    assert stay == ["2.000 ± 1.000", "0.850 ± 0.050"]
    assert (tmp_path / "top_two_share.png").stat().st_size > 0


@pytest.mark.parametrize(
    ("settings", "named"),
    [
        ({"algo": "td3", "overrides": [], "iterations": 3, "minutes": None, "num_envs": 8}, "algo 'td3'"),
        (None, "overrides []"),  # a done.json from before --set: PPO without overrides
    ],
)
def test_a_finished_run_of_other_settings_is_refused_before_any_training(tmp_path, settings, named):
    ablation = Ablation(
        "go1-flat", "safety.enabled", ("true", "false"), 1, 3, None, tmp_path, "cpu", 8,
        overrides=("algo.ppo.gamma=0.9",),
    )  # fmt: skip
    run_dir = ablation.run_dir("false", 0)
    run_dir.mkdir(parents=True)
    (run_dir / DONE).write_text(
        json.dumps({"checkpoint": "model_2.pt"} | ({"settings": settings} if settings else {}))
    )
    with pytest.raises(UserInputError, match=re.escape(f"was trained with {named}")):
        run_ablation(ablation)
    assert not ablation.run_dir("true", 0).exists()  # nothing trained


@pytest.mark.parametrize(
    ("algo", "key", "overrides", "refused"),
    [
        ("ddpg", "algo.ddpg.policy_delay", (" algo.ddpg.tau = 0.01",), None),
        ("ppo", "algo.ppo.learning_rate", ("algo.ppo.schedule=fixed",), None),
        ("ppo", "sim.decimation", (" algo.td3.tau = 0.01",), "algo.td3.tau"),
        ("ppo", "algo.td3", (), "algo.td3"),  # a whole table, under PPO
    ],
)
def test_only_the_trained_algorithms_table_may_be_set(algo, key, overrides, refused):
    values = {"algo.td3": ("{tau = 0.01}", "{tau = 0.02}"), "sim.decimation": ("2", "4")}.get(key, ("1", "2"))
    if refused is None:
        check_variants("go1-flat", overrides, key, values, algo)
    else:
        message = f"^{re.escape(refused)}: the runs train {algo} \\(--algo\\), which does not read"
        with pytest.raises(UserInputError, match=message):
            check_variants("go1-flat", overrides, key, values, algo)


def test_the_report_gives_each_variants_median_and_worst_time_to_the_bar(tmp_path):
    bar = Bar(0.15, 0.2, 0.02)
    ablation = Ablation(
        "go1-flat", "safety.enabled", ("true", "false"), 3, 3, None, tmp_path, "cpu", 8, bar=bar
    )
    # per variant and seed: (minutes, iteration) to the bar or None, and whether it held
    to_bars = {
        "true": [((1.0, 40), True), ((2.5, 90), True), ((1.5, 60), True)],
        "false": [((0.8, 30), True), (None, None), ((0.9, 30), False)],
    }
    for value, seeds in to_bars.items():
        for seed, (first, held) in enumerate(seeds):
            run_dir = ablation.run_dir(value, seed)
            _write_run(run_dir, [1.0, 2.0, 3.0], None, 0.1)
            done = json.loads((run_dir / DONE).read_text())
            minutes, iteration = first or (None, None)
            searched = {"bar": {"lin": 0.15, "yaw": 0.2, "falls": 0.02}, "every": 1}
            found = {"minutes_to_bar": minutes, "iteration_to_bar": iteration, "holds_after": held}
            done["to_bar"] = searched | found
            (run_dir / DONE).write_text(json.dumps(done))
    report = write_report(ablation).read_text()
    assert "lin-vel error ≤ 0.15 m/s, yaw-rate error ≤ 0.2 rad/s and fall rate ≤ 0.02" in report
    section = report[report.index("## Time to the bar") : report.index("## Final table")]
    rows = {
        line.split(" | ")[0]: line.split(" | ")[1:] for line in section.splitlines() if line.startswith("| `")
    }
    # checkpoint interval, median and worst minutes, median and worst iterations, every seed held
    assert rows["| `safety.enabled=true`"][:6] == ["50", "1.5", "2.5", "60", "90", "yes"]
    assert rows["| `safety.enabled=true`"][6] == "1.0 (40), held, 2.5 (90), held, 1.5 (60), held |"
    assert rows["| `safety.enabled=false`"][:6] == ["50", "0.9", "not met", "30", "not met", "no"]
    assert rows["| `safety.enabled=false`"][6] == "0.8 (30), held, not met, 0.9 (30), lost |"

    stricter = dataclasses.replace(ablation, bar=Bar(0.1, 0.2, 0.02))  # its runs were timed to another
    with pytest.raises(UserInputError, match=r"safety.enabled=true/seed_0 holds no time to this bar"):
        write_report(stricter)


def test_ablate_times_each_run_to_a_bar_and_a_new_bar_evaluates_again_without_training(tmp_path):
    out = tmp_path / "ablation"
    quick_eval = ("eval.duration_s=0.3", "eval.warmup_s=0.1", "eval.envs_per_command=1")
    argv = [
        "ablate", "go1-flat", "--vary", "algo.ppo.entropy_coef=0.0,0.01", "--iterations", "2",
        "--num-envs", "4", "--device", "cpu", "--out", out, *FAST_PPO,
        *as_cli_settings(("algo.ppo.save_interval=1", *quick_eval)),
    ]  # fmt: skip

    def time_to_bar(bar: str) -> tuple[str, dict[str, list[str]]]:
        result = run_cli(*argv, "--bar", bar)
        assert result.returncode == 0, result.stderr
        lines = (out / "report.md").read_text().splitlines()
        start = lines.index("## Time to the bar")
        rows = [line.split(" | ") for line in lines[start:] if line.startswith("| `")]
        return result.stdout, {row[0].strip("|` "): row[1:] for row in rows[:2]}

    stdout, rows = time_to_bar("10,10,1")  # met by every checkpoint: at iteration 0, and held
    assert stdout.count("evaluating its checkpoints for the bar") == 2
    for label in ("algo.ppo.entropy_coef=0.0", "algo.ppo.entropy_coef=0.01"):
        assert rows[label][0] == "1" and rows[label][3:6] == ["0", "0", "yes"], rows  # at iteration 0
    stdout, rows = time_to_bar("0,0,0")  # met by none
    assert stdout.count("finished earlier, skipped") == 2  # not trained again
    assert stdout.count("evaluating its checkpoints for the bar") == 2
    assert rows["algo.ppo.entropy_coef=0.0"][1:6] == ["not met"] * 4 + ["no"]
    stdout, _ = time_to_bar("0,0,0")
    assert "evaluating its checkpoints" not in stdout  # the same bar: done.json holds it
