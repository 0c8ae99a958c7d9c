"""train, play --record, eval and export, run as a user runs them, checked by what they wrote; play's
zero and random policies in this process, checked by the poses they recorded."""

from __future__ import annotations

import json

import numpy as np
import onnx
import onnxruntime
import torch
from tensordict import TensorDict

from locomotion.cli import main
from locomotion.config import load_task
from locomotion.deploy import read_spec
from locomotion.policy import build_actor
from locomotion.rollout import Rollout
from locomotion.train.checkpoint import load_checkpoint
from tests.conftest import actions_from_weights, run_cli


def test_train_writes_checkpoints_logs_and_config(trained_run):
    names = {p.name for p in trained_run.iterdir()}
    assert {"config.json", "run.json", "metrics.csv", "model_0.pt", "model_1.pt"} <= names
    assert any(name.startswith("events.out.tfevents") for name in names)
    assert "git" not in names  # rsl_rl's diff of the surrounding repositories: only with --log-git-diff
    config = json.loads((trained_run / "config.json").read_text())
    assert config["name"] == "go1-flat" and config["rewards"]["track_lin_vel_xy"]["std"] == 0.5
    assert json.loads((trained_run / "run.json").read_text())["algo"] == "ppo"
    tags = {line.split(",")[2] for line in (trained_run / "metrics.csv").read_text().splitlines()[1:]}
    assert {
        "Loss/value",
        "Perf/steps_per_s",
        "Perf/collection_time",
        "Perf/learning_time",
        "Perf/nan_resets",
    } <= tags
    checkpoint = load_checkpoint(trained_run / "model_1.pt")
    assert checkpoint["iter"] == 1 and checkpoint["meta"].algo == "ppo"
    assert {"actor_state_dict", "critic_state_dict", "optimizer_state_dict"} <= set(checkpoint)


def test_play_records_a_rollout(trained_run, tmp_path):
    out = tmp_path / "gait.npz"
    result = run_cli(
        "play",
        "go1-flat",
        "--checkpoint",
        trained_run / "model_1.pt",
        "--device",
        "cpu",
        "--num-envs",
        "3",
        "--steps",
        "20",
        "--record",
        out,
    )
    assert result.returncode == 0, result.stderr
    assert "lin-vel error" in result.stdout and "yaw-rate error" in result.stdout
    assert "nan" not in result.stdout  # 20 steps is shorter than the 1 s warm-up: half of them count
    rollout = Rollout.load(out)
    assert rollout.qpos.shape == (20, 3, 19) and rollout.rewards.shape[:2] == (20, 3)
    assert rollout.policy_dt == 0.02 and rollout.task == "go1-flat"
    assert "track_lin_vel_xy" in rollout.reward_names and "<mujoco" in rollout.scene_xml


def test_eval_prints_a_table_and_writes_json(trained_run, tmp_path):
    out = tmp_path / "eval.json"
    result = run_cli(
        "eval",
        "go1-flat",
        "--checkpoint",
        trained_run / "model_1.pt",
        "--device",
        "cpu",
        "--num-envs",
        "9",
        "--json",
        out,
    )
    assert result.returncode == 0, result.stderr
    assert "lin-vel err" in result.stdout and "distance m" in result.stdout and "all" in result.stdout
    assert "torque RMS N·m" in result.stdout and "CoT" in result.stdout  # the gait table
    report = json.loads(out.read_text())
    assert report["num_envs"] == 9 and len(report["per_command"]) == 9
    assert set(report["overall"]) == {
        "lin_vel_error",
        "yaw_rate_error",
        "fall_rate",
        "mean_episode_length_s",
        "distance_m",
        "air_time_s",
        "slip_m_s",
        "base_height_m",
        "roll_std_rad",
        "pitch_std_rad",
        "torque_rms_nm",
        "power_w",
        "cost_of_transport",
    }
    assert report["per_command"][1]["vx"] == 1.0
    # each reward term's rate per second, overall and per command, as the last table prints them
    terms = list(load_task("go1-flat").rewards)
    assert list(report["overall_reward_per_s"]) == terms and "reward /s" in result.stdout
    assert [row["vx"] for row in report["reward_per_s"]] == [row["vx"] for row in report["per_command"]]
    assert list(report["reward_per_s"][1])[3:] == terms


def test_export_onnx_matches_the_torch_policy(trained_run, tmp_path):
    result = run_cli("export", trained_run / "model_1.pt", "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["policy.json", "policy.onnx", "policy.pt2"]
    spec = read_spec((tmp_path / "policy.json").read_text())
    metadata = {p.key: p.value for p in onnx.load(tmp_path / "policy.onnx").metadata_props}
    assert read_spec(metadata["locomotion_policy"]) == spec and metadata["schema_version"] == "3"
    assert [t.name for t in spec.observations.terms][:2] == ["base_lin_vel", "base_ang_vel"]
    assert len(spec.joints) == 12 and spec.observations.normalizer == "in_graph"

    checkpoint = load_checkpoint(trained_run / "model_1.pt")
    obs = torch.randn(5, spec.observations.size)
    critic_dim = checkpoint["meta"].obs_sizes["critic"]
    groups = TensorDict({"policy": obs, "critic": torch.zeros(5, critic_dim)}, batch_size=[5])
    expected = actions_from_weights(checkpoint, obs, num_actions=12)
    with torch.no_grad():  # and the loader that play and export share agrees
        np.testing.assert_allclose(build_actor(checkpoint, groups, 12)(groups).numpy(), expected, atol=1e-5)
    session = onnxruntime.InferenceSession(str(tmp_path / "policy.onnx"))
    (actions,) = session.run(["actions"], {"obs": obs.numpy()})
    np.testing.assert_allclose(actions, expected, rtol=1e-4, atol=1e-5)

    extra = {"policy.json": ""}
    program = torch.export.load(tmp_path / "policy.pt2", extra_files=extra)
    assert read_spec(extra["policy.json"]) == spec
    np.testing.assert_allclose(program.module()(obs).detach().numpy(), expected, rtol=1e-5, atol=1e-6)


def test_bench_with_zero_actions_names_the_device_it_picked():
    result = run_cli("bench", "--robot", "go1", "--num-envs", "2", "--steps", "3", "--policy", "zero")
    assert result.returncode == 0, result.stderr
    assert "policy zero" in result.stdout and "env steps/s" in result.stdout
    device = "cuda:0" if torch.cuda.is_available() else "cpu"
    assert f"note: running on {device}: " in result.stderr  # one line of ours: --device was left out
    assert "Warp CUDA warning" not in result.stderr  # Warp's, on a machine without a CUDA driver


def test_play_zero_holds_the_default_pose_and_random_does_not(tmp_path, capsys):
    joints = {}
    for policy in ("zero", "random"):  # in this process: Warp's kernels are loaded already
        out = tmp_path / f"{policy}.npz"
        argv = ["play", "go1-flat", "--policy", policy, "--device", "cpu", "--num-envs", "2"]
        assert main([*argv, "--steps", "25", "--record", str(out)]) == 0
        assert f"policy {policy}" in capsys.readouterr().out
        rollout = Rollout.load(out)
        assert rollout.checkpoint == policy
        joints[policy] = rollout.qpos[:, :, 7:]  # [T, R, 12] joint angles
    assert np.abs(joints["zero"] - joints["zero"][0]).max() < 0.3  # the pose held, the knees sag a little
    # rad per step once settled (after 0.2 s): zero stays still (0.003 measured), random jitters (0.04)
    motion = {p: np.abs(np.diff(j[10:], axis=0)).mean() for p, j in joints.items()}
    assert motion["zero"] < 0.01 < motion["random"]


def test_play_policy_refuses_a_checkpoint(trained_run):
    result = run_cli("play", "go1-flat", "--policy", "zero", "--checkpoint", trained_run / "model_1.pt")
    assert result.returncode == 2 and "--policy zero runs no checkpoint" in result.stderr
    result = run_cli("play", trained_run / "model_1.pt", "--policy", "random")
    assert result.returncode == 2 and "give the task or the run directory of" in result.stderr
