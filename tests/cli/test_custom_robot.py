"""A robot and task file of the user's own (tests/robots/quad, written as MuJoCo Menagerie writes
models, its mesh files absent): bench, train, then play, eval and export given the run directory only."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import mujoco
import pytest

from locomotion import deploy
from locomotion.cli.runs import resumed_run, task_and_checkpoint
from locomotion.errors import UserInputError
from locomotion.policy import bundled_policy
from tests.conftest import FAST_PPO, QUAD_ROBOT, QUAD_TASK, run_cli


@pytest.fixture(scope="session")
def quad_run(tmp_path_factory) -> tuple[Path, str]:
    """A 2-iteration run of the quad's own task file on the CPU, and what train printed."""
    run_dir = tmp_path_factory.mktemp("runs") / "quad"
    result = run_cli(
        "train", QUAD_TASK, "--device", "cpu", "--num-envs", "8", "--iterations", "2", "--run-dir", run_dir,
        *FAST_PPO,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    return run_dir, result.stdout


def test_bench_runs_the_robot(tmp_path):
    result = run_cli("bench", "--robot", QUAD_ROBOT, "--device", "cpu", "--num-envs", "16", "--steps", "10")
    assert result.returncode == 0, result.stderr
    assert "worlds 16" in result.stdout and "physics steps/s" in result.stdout
    (note,) = [line for line in result.stderr.splitlines() if line.startswith("note:")]  # what changed, once
    assert "<option> replaced (impratio 100 -> 1, cone elliptic -> pyramidal" in note


def test_train_prints_commands_that_play_and_eval_the_run(quad_run):
    run_dir, stdout = quad_run
    assert {"config.json", "model_0.pt", "model_1.pt"} <= {p.name for p in run_dir.iterdir()}
    assert json.loads((run_dir / "config.json").read_text())["name"] == "quad-flat"
    hints = {
        line.split(":", 1)[0]: line.split(":", 1)[1].strip() for line in stdout.splitlines() if "it:" in line
    }
    assert hints == {"Watch it": f"locomotion play {run_dir}", "Evaluate it": f"locomotion eval {run_dir}"}
    _, *args = shlex.split(hints["Watch it"])
    result = run_cli(*args, "--device", "cpu", "--num-envs", "2", "--steps", "20")
    assert result.returncode == 0, result.stderr
    assert f"play quad-flat  checkpoint {run_dir / 'model_1.pt'}  robots 2  steps 20" in result.stdout
    assert "lin-vel error" in result.stdout and "nan" not in result.stdout


def test_eval_takes_the_task_from_the_run_directory(quad_run, tmp_path):
    run_dir, _ = quad_run
    out = tmp_path / "eval.json"
    result = run_cli("eval", run_dir, "--device", "cpu", "--num-envs", "3", "--json", out)
    assert result.returncode == 0, result.stderr
    report = json.loads(out.read_text())
    assert report["task"] == "quad-flat" and report["checkpoint"] == str(run_dir / "model_1.pt")
    assert [(c["vx"], c["wz"]) for c in report["per_command"]] == [(0.5, 0.0), (0.0, 1.0), (0.0, 0.0)]


def test_export_of_the_run_drives_the_robot_in_plain_mujoco(quad_run, tmp_path):
    run_dir, _ = quad_run
    result = run_cli("export", run_dir, "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    assert "loads files" not in result.stdout  # its meshes were dropped: the scene is self-contained
    controller = deploy.load_export(tmp_path)
    spec, scene = controller.spec, controller.scene
    assert spec.robot.name == "quad" and spec.robot.feet == ("FR", "FL", "RR", "RL")  # the foot geoms
    assert spec.falls.contact_bodies[0] == "trunk" and len(spec.joints) == 12
    data = mujoco.MjData(scene.model)
    controller.start(data)
    data.ctrl[scene.actuators] = scene.default_pos
    for _ in range(200):  # 1 s standing under PD
        mujoco.mj_step(scene.model, data)
    reading = scene.read(data, command=[0.0, 0.0, 0.0], last_action=controller.last_action)
    assert list(reading.foot_contact) == [True] * 4 and not scene.fallen(data)


def test_a_run_directory_or_a_checkpoint_in_it_names_its_task(quad_run):
    run_dir, _ = quad_run
    task, checkpoint = task_and_checkpoint(str(run_dir), None)
    assert (task.name, checkpoint) == ("quad-flat", run_dir / "model_1.pt")  # the newest
    task, checkpoint = task_and_checkpoint(str(run_dir / "model_0.pt"), None, ("eval.duration_s=2",))
    assert (task.name, task.eval.duration_s, checkpoint) == ("quad-flat", 2.0, run_dir / "model_0.pt")
    task, _ = task_and_checkpoint(str(bundled_policy("go1-flat")), None)  # a checkpoint on its own
    assert task.name == "go1-flat"
    with pytest.raises(UserInputError, match=r"Unknown task 'quad-flat'.*or give a task .toml path, a run"):
        task_and_checkpoint("quad-flat", None)


def test_resume_takes_a_run_directory_or_its_newest_checkpoint(quad_run):
    run_dir, _ = quad_run
    assert resumed_run(run_dir) == run_dir and resumed_run(run_dir / "model_1.pt") == run_dir
    with pytest.raises(UserInputError, match=r"resumes from its newest checkpoint, model_1.pt"):
        resumed_run(run_dir / "model_0.pt")
