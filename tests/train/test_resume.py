"""A run killed with SIGKILL resumes from its last checkpoint, with nothing in its directory corrupted."""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
import time

import torch

from locomotion.cli import main
from locomotion.train.checkpoint import latest_checkpoint, load_checkpoint
from tests.conftest import logged_iterations, run_cli

UPDATES_PER_ITERATION = 5 * 4  # PPO epochs × mini-batches


def _adam_steps(checkpoint) -> float:
    return max(float(s["step"]) for s in checkpoint["optimizer_state_dict"]["state"].values())


def test_resume_after_sigkill(tmp_path):
    run_dir = tmp_path / "run"
    command = [
        sys.executable,
        "-m",
        "locomotion",
        "train",
        "go1-flat",
        "--device",
        "cpu",
        "--num-envs",
        "8",
        "--iterations",
        "1000",
        "--run-dir",
        str(run_dir),
        "--set",
        "algo.ppo.save_interval=1",
    ]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 240
    while not (run_dir / "model_3.pt").exists():
        assert process.poll() is None, process.stderr.read()
        assert time.monotonic() < deadline, "training never reached iteration 3"
        time.sleep(0.2)
    os.kill(process.pid, signal.SIGKILL)
    process.wait()

    last = latest_checkpoint(run_dir)
    killed_at = load_checkpoint(last)
    for path in run_dir.glob("model_*.pt"):  # every checkpoint on disk is whole
        load_checkpoint(path)
    # A kill in the middle of a save leaves its temporary file; make sure one is there for resume to clear.
    (run_dir / f".model_{killed_at['iter'] + 1}.pt.cut.tmp").write_bytes(b"half a checkpoint")

    result = run_cli("train", "--resume", run_dir, "--iterations", "2", "--device", "cpu")
    assert result.returncode == 0, result.stderr
    assert f"iteration {killed_at['iter'] + 1}" in result.stdout
    assert not list(run_dir.glob(".*.tmp"))

    resumed = load_checkpoint(latest_checkpoint(run_dir))
    assert resumed["iter"] == killed_at["iter"] + 2  # the counter went on from the checkpoint
    # The optimizer went on from its saved state: Adam's step count grew by exactly two iterations.
    assert _adam_steps(resumed) == _adam_steps(killed_at) + 2 * UPDATES_PER_ITERATION
    # So did the observation normalizer: its sample count grew by two rollouts (24 steps × 8 envs).
    count = "obs_normalizer.count"
    assert resumed["actor_state_dict"][count] == killed_at["actor_state_dict"][count] + 2 * 24 * 8
    assert not torch.equal(
        resumed["actor_state_dict"]["mlp.0.weight"], killed_at["actor_state_dict"]["mlp.0.weight"]
    )

    with open(run_dir / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    iterations = [int(r["iteration"]) for r in rows]
    assert max(iterations) == resumed["iter"]
    value_loss_iterations = [int(r["iteration"]) for r in rows if r["tag"] == "Loss/value"]
    assert value_loss_iterations == sorted(set(value_loss_iterations))  # no iteration logged twice
    # The training clock went on from the last row before the kill instead of restarting at zero.
    seconds = [float(r["wall_time_s"]) for r in rows]
    assert seconds == sorted(seconds)


def test_resume_falls_back_past_an_unreadable_checkpoint(trained_run, tmp_path, capsys):
    run_dir = tmp_path / "run"
    shutil.copytree(trained_run, run_dir)
    newest = run_dir / "model_1.pt"
    newest.write_bytes(newest.read_bytes()[: newest.stat().st_size // 2])  # as a full disk leaves it
    assert main(["train", "--resume", str(run_dir), "--iterations", "1", "--device", "cpu"]) == 0
    out = capsys.readouterr().out.splitlines()
    skipped = f"Skipped model_1.pt: {newest} is not a readable checkpoint (corrupt, empty, or holding "
    assert [line for line in out if line.startswith("Skipped")] == [
        f"{skipped}objects other than tensors and plain data, which are never unpickled)"
    ]
    assert f"Resuming {run_dir} from model_0.pt: iteration 1" in out
    assert load_checkpoint(newest)["iter"] == 1  # iteration 1 again, written whole this time
    assert logged_iterations(run_dir) == [0, 1]


def test_resume_of_a_run_killed_before_its_first_checkpoint_starts_over(trained_run, tmp_path, capsys):
    run_dir = tmp_path / "run"
    shutil.copytree(trained_run, run_dir)
    for checkpoint in run_dir.glob("model_*.pt"):
        checkpoint.unlink()
    assert main(["train", "--resume", str(run_dir), "--iterations", "1", "--device", "cpu"]) == 0
    assert f"{run_dir} holds no checkpoint yet: starting over at iteration 0" in capsys.readouterr().out
    assert load_checkpoint(run_dir / "model_0.pt")["iter"] == 0
    assert logged_iterations(run_dir) == [0]  # the killed run's rows are gone
