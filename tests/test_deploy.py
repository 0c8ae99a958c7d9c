"""The plain-MuJoCo runner of an export folder: standalone, walking, tracking as eval measures, the same
observations and actions as the env, and one-line errors for bad folders and policy.json files."""

from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from locomotion import deploy
from locomotion.config import load_task
from locomotion.evaluate import eval_env, evaluate
from locomotion.policy import bundled_policy
from tests.cli.test_errors import assert_one_line_error
from tests.conftest import assert_runner_matches_env, run_cli

TRAINING_PACKAGES = {"locomotion", "torch", "warp", "mujoco_warp", "tensordict", "rsl_rl", "onnx"}

# Run as a user runs the copied file, then list which training packages the process imported.
COPIED_RUN = """
import sys
sys.path.insert(0, sys.argv[1])
import deploy
code = deploy.main([sys.argv[2], "--command", "0.5,0,0", "--seconds", "20"])
print("imported:", sorted({{m.split(".")[0] for m in sys.modules}} & set({training})))
sys.exit(code)
"""


def test_a_copied_runner_walks_the_bundled_policy_for_20_s(go1_export, tmp_path):
    shutil.copy(deploy.__file__, tmp_path / "deploy.py")
    script = COPIED_RUN.format(training=sorted(TRAINING_PACKAGES))
    result = subprocess.run(
        [sys.executable, "-c", script, str(tmp_path), str(go1_export)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[-1] == "imported: []"
    # (+0.5, +0.0, +0.0)  lin err  yaw err  falls  episode s  distance m
    label, *values = lines[2].rsplit(maxsplit=5)
    assert label.strip() == "(+0.5, +0.0, +0.0)"
    lin, _, falls, episode, distance = values
    assert falls == "0.0%" and float(episode) == 20.0
    assert 0.9 * 0.5 * 20 < float(distance) < 1.1 * 0.5 * 20 and float(lin) < 0.1


def test_the_runner_tracks_the_eval_commands_as_eval_does(go1_export):
    task = load_task("go1-flat")
    report = evaluate(eval_env(task, len(task.eval.commands), "cpu"), bundled_policy("go1-flat"))
    controller = deploy.load_export(go1_export)
    spec = controller.spec.evaluation
    assert spec.commands == task.eval.commands and spec.duration_s == task.eval.duration_s
    for command, row in zip(task.eval.commands, report.per_command, strict=True):
        (segment,) = deploy.run_schedule(controller, [(command, spec.duration_s)], spec.warmup_s)
        ours = segment.summary(controller.spec.control.policy_dt)
        print(command, f"lin {ours['lin_vel_error']:.4f} vs {row['lin_vel_error']:.4f}")
        print(command, f"yaw {ours['yaw_rate_error']:.4f} vs {row['yaw_rate_error']:.4f}")
        assert abs(ours["lin_vel_error"] - row["lin_vel_error"]) <= 0.05, command
        assert abs(ours["yaw_rate_error"] - row["yaw_rate_error"]) <= 0.05, command
        assert ours["fall_rate"] == row["fall_rate"] == 0.0


def test_a_schedule_runs_its_segments_in_order(go1_export):
    controller = deploy.load_export(go1_export)
    schedule = [((0.5, 0.0, 0.0), 2.0), ((0.0, 0.0, 0.0), 1.0)]
    walk, stand = deploy.run_schedule(controller, schedule, warmup_s=1.0)
    assert walk.steps_up == 100 and stand.steps_up == 50  # 2 s and 1 s at 50 Hz
    assert walk.samples == 50 and stand.samples == 50  # the 1 s warm-up counts in the first only
    assert walk.distance > 0.6 and stand.distance < 0.2


def test_the_runner_sees_and_acts_as_the_env_go1(go1_export):
    assert_runner_matches_env(bundled_policy("go1-flat"), go1_export)


@pytest.fixture(scope="module")
def g1_export(tmp_path_factory) -> tuple[Path, Path]:
    """A 1-iteration g1-flat PPO run on the CPU, exported."""
    run_dir = tmp_path_factory.mktemp("runs") / "g1"
    result = run_cli(
        "train", "g1-flat", "--device", "cpu", "--num-envs", "4", "--iterations", "1", "--run-dir", run_dir
    )
    assert result.returncode == 0, result.stderr
    result = run_cli("export", run_dir / "model_0.pt", "--out", run_dir / "export")
    assert result.returncode == 0, result.stderr
    return run_dir / "model_0.pt", run_dir / "export"


def test_the_runner_sees_and_acts_as_the_env_g1(g1_export):
    checkpoint, export_dir = g1_export
    spec = deploy.load_export(export_dir).spec
    assert spec.robot.name == "g1" and len(spec.joints) == 12
    assert spec.falls.max_tilt == 0.8 and spec.falls.min_base_height == 0.4
    assert_runner_matches_env(checkpoint, export_dir)


def _edited(go1_export: Path, tmp_path: Path, edit) -> Path:
    """A copy of the export folder whose policy.json went through `edit(raw)`."""
    out = tmp_path / "edited"
    shutil.copytree(go1_export, out)
    raw = json.loads((out / "policy.json").read_text())
    edit(raw)
    (out / "policy.json").write_text(json.dumps(raw))
    return out


def test_a_schema_2_policy_json_reads_its_filter_without_a_braking_distance(go1_export, tmp_path):
    # schema 2's filter had neither a braking distance nor the one-way coast: the runner filters as
    # its training did
    def schema_2(raw):
        _set("schema_version", 2)(raw)
        _set("safety.braking_time", KeyError)(raw)
        _set("safety.one_way_coast", KeyError)(raw)

    safety = deploy.load_export(_edited(go1_export, tmp_path, schema_2)).spec.safety
    assert (safety.braking_time, safety.one_way_coast) == (0.0, False)
    safety = deploy.load_export(go1_export).spec.safety  # schema 3 carries its own
    assert (safety.braking_time, safety.one_way_coast) == (0.06, True)


def test_a_schema_3_policy_json_without_the_one_way_coast_is_one_line(go1_export, tmp_path):
    # written by a development version between the braking time and the one-way coast
    folder = _edited(go1_export, tmp_path, _set("safety.one_way_coast", KeyError))
    with pytest.raises(deploy.DeployError, match=r"policy.json: missing field 'safety.one_way_coast'$"):
        deploy.load_export(folder)


def _set(path: str, value: Any) -> Callable[[dict], None]:
    def edit(raw: dict) -> None:
        *parents, leaf = path.split(".")
        node = raw
        for part in parents:
            node = node[int(part)] if part.isdigit() else node[part]
        if value is KeyError:
            del node[leaf]
        elif leaf.isdigit():
            node[int(leaf)] = value
        else:
            node[leaf] = value

    return edit


BAD_SPECS = [
    ("wrong schema version", _set("schema_version", 1), "schema_version is 1; this runner reads 3 and 2"),
    ("missing field", _set("control.decimation", KeyError), "missing field 'control.decimation'"),
    (
        "joint the MJCF lacks",
        _set("joints.3.name", "FL_hip_jointt"),
        "joints[3].name 'FL_hip_jointt' is not a joint of robot.mjcf",
    ),
    (
        "safety rate out of range",
        _set("safety.velocity_alpha", 0.0),
        "safety.velocity_alpha must be in (0, 1], got 0.0",
    ),
    (
        "negative braking time",
        _set("safety.braking_time", -0.1),
        "safety.braking_time must be >= 0, got -0.1",
    ),
]


@pytest.mark.parametrize(("case", "edit", "message"), BAD_SPECS, ids=[c[0] for c in BAD_SPECS])
def test_a_bad_policy_json_is_one_line_naming_it(go1_export, tmp_path, case, edit, message):
    folder = _edited(go1_export, tmp_path, edit)
    assert_one_line_error(run_cli("sim2sim", folder, "--command", "0.5,0,0"), "sim2sim", message)


MORE_BAD_SPECS = [
    ("unknown field", _set("control.kp", 35.0), "unknown field 'control.kp'"),
    ("wrong type", _set("control.decimation", "4"), "control.decimation: expected an integer, got '4'"),
    ("edited MJCF", _set("robot.mjcf", "<mujoco/>"), "robot.mjcf does not match robot.mjcf_sha256"),
    (
        "unknown term",
        _set("observations.terms.0.name", "base_speed"),
        "observations.terms[0].name 'base_speed' is not a term this runner computes",
    ),
    ("wrong size", _set("observations.size", 47), "observations.size is 47, but the terms make 48 values"),
    ("unknown base", _set("robot.base_body", "torso"), "robot.base_body 'torso' is not a body of robot.mjcf"),
    (
        "safety without a gain",
        lambda raw: (_set("safety.enabled", True)(raw), _set("joints.3.kp", 0.0)(raw)),
        "safety.enabled needs kp > 0; joints[3].kp is 0.0",
    ),
]


@pytest.mark.parametrize(("case", "edit", "message"), MORE_BAD_SPECS, ids=[c[0] for c in MORE_BAD_SPECS])
def test_the_standalone_runner_names_the_bad_field(go1_export, tmp_path, capsys, case, edit, message):
    folder = _edited(go1_export, tmp_path, edit)
    assert deploy.main([str(folder)]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("sim2sim: error: ") and message in line


def test_bad_arguments_are_one_line(go1_export, tmp_path, monkeypatch):
    result = run_cli("sim2sim", go1_export, "--command", "0.5,0", "--seconds", "1")
    assert result.returncode == 2 and "expected VX,VY,YAW (three numbers), got '0.5,0'" in result.stderr
    with pytest.raises(
        deploy.DeployError, match="give one --seconds per --command: 2 --command, 1 --seconds"
    ):
        deploy.run(_args(go1_export, commands=[(0.5, 0, 0), (0, 0, 0)], seconds=[1.0]))
    with pytest.raises(deploy.DeployError, match=r"holds no policy\.json"):
        deploy.run(_args(tmp_path))
    if sys.platform.startswith("linux"):
        monkeypatch.delenv("DISPLAY", raising=False)
        monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
        with pytest.raises(deploy.DeployError, match="--viewer needs a display"):
            deploy.run(_args(go1_export, viewer=True))


def _args(folder: Path, commands=(), seconds=(), viewer=False) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    deploy.add_arguments(parser)
    args = parser.parse_args([str(folder)])
    args.commands, args.seconds, args.viewer = list(commands), list(seconds), viewer
    return args


def test_the_all_row_weighs_errors_by_counted_steps():
    # 3 counted steps with 0.3 m/s in total and 1 step with 0.5: (0.3 + 0.5) / 4 = 0.2 m/s
    a = deploy.Tracking((0.5, 0, 0), lin_error=0.3, yaw_error=0.0, samples=3, steps_up=3, distance=1.0)
    b = deploy.Tracking((0, 0, 0), lin_error=0.5, yaw_error=0.4, samples=1, steps_up=1, fell=True)
    row = deploy.overall([a, b], policy_dt=0.02)
    assert math.isclose(row["lin_vel_error"], 0.2) and math.isclose(row["yaw_rate_error"], 0.1)
    assert row["fall_rate"] == 0.5 and math.isclose(row["mean_episode_length_s"], 0.04)
    assert math.isclose(row["distance_m"], 0.5)
    assert math.isnan(deploy.Tracking((0, 0, 0)).summary(0.02)["lin_vel_error"])


def test_the_spec_carries_the_limits_and_the_runner_filters_as_it_says(go1_export, tmp_path, monkeypatch):
    spec = deploy.read_spec((go1_export / "policy.json").read_text())
    assert spec.safety == deploy.Safety(
        enabled=False, position_alpha=0.2, velocity_alpha=0.5, braking_time=0.06, one_way_coast=True
    )  # the task's
    hip, _, calf = spec.joints[:3]
    assert hip.position_range == pytest.approx((-0.863, 0.863)) and hip.velocity_limit == 30.1
    assert calf.effort_limit == 35.55 and calf.velocity_limit == 20.06
    folder = tmp_path / "export"
    shutil.copytree(go1_export, folder)
    raw = json.loads((folder / "policy.json").read_text())
    safety = {"position_alpha": 0.3, "velocity_alpha": 0.4, "braking_time": 0.05, "one_way_coast": True}
    raw["safety"] = {"enabled": True} | safety
    (folder / "policy.json").write_text(json.dumps(raw))
    calls = []
    original = deploy.safe_intervals

    def recorded(q, qd, previous, limits, kp, kd, safety, dt, settles):
        calls.append((q.copy(), previous.copy(), safety, dt, limits[2], settles))
        return original(q, qd, previous, limits, kp, kd, safety, dt, settles)

    monkeypatch.setattr(deploy, "safe_intervals", recorded)
    filtered = []  # (q* in, q* out) of each step
    clip = deploy.safe_target

    def recorded_clip(target, intervals):
        filtered.append((target.copy(), clip(target, intervals)))
        return filtered[-1][1]

    monkeypatch.setattr(deploy, "safe_target", recorded_clip)
    controller = deploy.load_export(folder)
    data = mujoco.MjData(controller.scene.model)
    controller.start(data)
    applied = []
    for _ in range(5):
        controller.step(data, np.array([0.5, 0.0, 0.0]))
        applied.append(data.ctrl[controller.scene.actuators].copy())
    assert (
        len(calls) == 5 and calls[0][2] == deploy.Safety(True, 0.3, 0.4, 0.05, True) and calls[0][3] == 0.02
    )
    np.testing.assert_array_equal(calls[0][1], calls[0][0])  # after a reset, q*_prev = q: e = 0
    for (_, previous, *_), last in zip(calls[1:], applied, strict=False):
        np.testing.assert_array_equal(previous, last)  # then the target it applied last step
    np.testing.assert_array_equal(calls[0][4], [30.1, 30.1, 20.06] * 4)
    np.testing.assert_array_equal(calls[0][5], [0.0] * 12)  # no go1 PD settles within a step
    assert len(filtered) == 5 and any(not np.array_equal(given, safe) for given, safe in filtered)
    for (_, safe), ctrl in zip(filtered, applied, strict=True):
        np.testing.assert_array_equal(ctrl, safe)  # the filter's target is the one applied
