"""terrain --png, eval --terrain-matrix, ablate and resumed curricula, run as a user runs them, on a
tiny terrain."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from locomotion.ablation import parse_vary
from locomotion.config import load_task
from locomotion.env.env import LocomotionEnv
from locomotion.errors import UserInputError
from locomotion.paths import data_dir
from locomotion.train.checkpoint import checkpoints, iteration_of, load_checkpoint, save_atomic
from locomotion.train.logger import read_metrics
from tests.conftest import TOOLS, load_tool, run_cli

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def tiny_task(tmp_path_factory) -> Path:
    """go1-rough on a 2 × 2 grid of tiles, with a 1.5 s terrain-matrix walk: quick on a CPU."""
    text = (data_dir("tasks") / "go1-rough.toml").read_text()
    edits = {
        'name = "go1-rough"': 'name = "tiny-rough"',
        "num_levels = 10": "num_levels = 2",
        "num_cols = 20": "num_cols = 2",
        "terrain_duration_s = 5.0": "terrain_duration_s = 1.5",
        "terrain_envs_per_cell = 4": "terrain_envs_per_cell = 1",
    }
    for old, new in edits.items():
        assert old in text
        text = text.replace(old, new)
    start = text.index("proportions = {")
    text = text[:start] + "proportions = { stairs_up = 1.0, wave = 1.0 }" + text[text.index("\n", start) :]
    path = tmp_path_factory.mktemp("tasks") / "tiny-rough.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def tiny_run(tiny_task, tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("runs") / "tiny"
    result = run_cli(
        "train", tiny_task, "--device", "cpu", "--num-envs", "4", "--iterations", "1", "--run-dir", run_dir
    )
    assert result.returncode == 0, result.stderr
    return run_dir


def test_terrain_preview_writes_a_png(tmp_path):
    out = tmp_path / "terrain.png"
    result = run_cli("terrain", "go1-rough", "--png", out)
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:8] == PNG and out.stat().st_size > 10_000


def test_terrain_preview_of_flat_ground_is_refused(tmp_path):
    result = run_cli("terrain", "go1-flat", "--png", tmp_path / "x.png")
    assert result.returncode == 2 and "is on flat ground" in result.stderr


def test_eval_terrain_matrix_writes_csv_json_and_heatmap(tiny_task, tiny_run, tmp_path):
    out = tmp_path / "matrix"
    result = run_cli(
        "eval",
        tiny_task,
        "--checkpoint",
        tiny_run / "model_0.pt",
        "--terrain-matrix",
        "--out",
        out,
        "--device",
        "cpu",
    )
    assert result.returncode == 0, result.stderr
    rows = json.loads((out / "terrain_matrix.json").read_text())
    assert [(r["type"], r["level"]) for r in rows] == [
        ("stairs_up", 0),
        ("stairs_up", 1),
        ("wave", 0),
        ("wave", 1),
    ]
    assert {"success_rate", "distance_m", "lin_vel_error", "fall_rate"} <= set(rows[0])
    assert (out / "terrain_matrix.csv").read_text().startswith("type,level,success_rate")
    assert (out / "terrain_matrix.png").read_bytes()[:8] == PNG


def test_ablate_writes_every_file_of_the_report_and_skips_finished_runs(tiny_task, tmp_path):
    out = tmp_path / "ablation"
    argv = [
        "ablate",
        tiny_task,
        "--vary",
        "terrain.curriculum=true,false",
        "--seeds",
        "1",
        "--iterations",
        "1",
        "--num-envs",
        "4",
        "--device",
        "cpu",
        "--out",
        out,
    ]
    result = run_cli(*argv)
    assert result.returncode == 0, result.stderr
    for name in (
        "report.md",
        "learning_curves.png",
        "terrain_level.png",
        "top_two_share.png",
        "terrain_matrix.png",
    ):
        assert (out / name).stat().st_size > 0, name
    for value in ("true", "false"):
        run_dir = out / "runs" / f"terrain.curriculum={value}" / "seed_0"
        assert (run_dir / "done.json").exists() and (run_dir / "eval" / "terrain_matrix.json").exists()
    report = (out / "report.md").read_text()
    assert "`terrain.curriculum=true`" in report and "`terrain.curriculum=false`" in report
    assert "![terrain matrix" in report and "success_rate" in report

    again = run_cli(*argv)
    assert again.returncode == 0, again.stderr
    assert again.stdout.count("finished earlier, skipped") == 2


def test_vary_parsing():
    assert parse_vary("terrain.curriculum=true,false") == ("terrain.curriculum", ("true", "false"))
    assert parse_vary("commands.lin_vel_x=[-1, 1],[-2, 2]") == ("commands.lin_vel_x", ("[-1, 1]", "[-2, 2]"))
    with pytest.raises(UserInputError, match="at least two values"):
        parse_vary("terrain.curriculum=true")


def test_an_env_continues_saved_curricula_on_the_saved_tiles(tiny_task):
    env = LocomotionEnv(load_task(tiny_task), 4, device="cpu")
    levels, ranges = torch.tensor([1, 0, 1, 1]), env.commands.ranges * 0.5
    env.load_curriculum_state({"command_ranges": ranges, "terrain_levels": levels})
    curriculum = env.terrain_curriculum
    assert torch.equal(curriculum.level, levels) and torch.equal(env.commands.ranges, ranges)
    assert torch.equal(env.origins, curriculum.origins())  # every robot respawned on its tile
    assert (env.state.base_pos[:, :2] - env.origins[:, :2]).norm(dim=1).max() < 1.0


def resume_doctored(tiny_run, tmp_path, doctor):
    """Resume a copy of the tiny run for one iteration after `doctor` edited its checkpoint in place;
    returns the CLI's result, the run dir and the checkpoint as doctored."""
    run_dir = tmp_path / "run"
    shutil.copytree(tiny_run, run_dir)
    checkpoint = load_checkpoint(run_dir / "model_0.pt")
    doctor(checkpoint)
    save_atomic(checkpoint, run_dir / "model_0.pt")
    result = run_cli("train", "--resume", run_dir, "--iterations", "1", "--device", "cpu")
    assert result.returncode == 0, result.stderr
    return result, run_dir, checkpoint


def test_a_resumed_run_continues_its_curricula(tiny_run, tmp_path):
    def set_ranges(checkpoint):
        assert checkpoint["curricula"]["terrain_levels"].shape == (4,)
        # go1-rough has no command curriculum, so ranges set here must come back unchanged
        checkpoint["curricula"]["command_ranges"] = torch.tensor([[-0.3, 0.3], [-0.2, 0.2], [-0.1, 0.1]])

    result, run_dir, checkpoint = resume_doctored(tiny_run, tmp_path, set_ranges)
    assert "curricula start over" not in result.stdout
    resumed = load_checkpoint(run_dir / "model_1.pt")["curricula"]
    assert torch.equal(resumed["command_ranges"], checkpoint["curricula"]["command_ranges"])


def test_a_resumed_checkpoint_without_curricula_says_they_start_over(tiny_run, tmp_path):
    def drop_curricula(checkpoint):  # as written before checkpoints held them
        del checkpoint["curricula"]

    result, _, _ = resume_doctored(tiny_run, tmp_path, drop_curricula)
    assert "model_0.pt holds no curriculum state: the curricula start over" in result.stdout


matrix_curve = load_tool("matrix_curve")


def test_a_matrix_curve_row_means_the_cells_overall_and_per_type():
    matrix = [
        {"type": "stairs_up", "level": 0, "success_rate": 1.0},
        {"type": "stairs_up", "level": 1, "success_rate": 0.5},
        {"type": "wave", "level": 0, "success_rate": 0.5},
        {"type": "wave", "level": 1, "success_rate": 0.0},
    ]
    row = matrix_curve.curve_row(10, 1.234, {"mean_level": 0.75, "top_two_share": 0.5}, matrix)
    assert row == {
        "iteration": 10,
        "minutes": 1.23,
        "mean_level": 0.75,
        "top_two_share": 0.5,
        "mean_success": 0.5,
        "success_stairs_up": 0.75,
        "success_wave": 0.25,
    }


def test_matrix_curve_evaluates_each_checkpoint_of_a_run(tiny_run):
    result = subprocess.run(
        [sys.executable, str(TOOLS / "matrix_curve.py"), str(tiny_run), "--device", "cpu"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr
    with open(tiny_run / "matrix_curve.csv") as f:
        rows = list(csv.DictReader(f))
    iterations = sorted(iteration_of(p) for p in checkpoints(tiny_run))
    assert [int(row["iteration"]) for row in rows] == iterations
    logged = {it: value for it, _, value in read_metrics(tiny_run)["Curriculum/mean_level"]}
    for row in rows:
        assert float(row["mean_level"]) == pytest.approx(logged[int(row["iteration"])], abs=5e-4)
        assert 0 <= float(row["mean_success"]) <= 1
        assert {"top_two_share", "success_stairs_up", "success_wave"} <= set(row)


def test_matrix_curve_of_a_flat_run_is_one_line(trained_run):
    result = subprocess.run(
        [sys.executable, str(TOOLS / "matrix_curve.py"), str(trained_run), "--device", "cpu"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 1
    message = f"{trained_run}: Task 'go1-flat' has no terrain grid (terrain.kind = 'plane')"
    assert result.stderr.strip().splitlines() == [message]
