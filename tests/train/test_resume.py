"""A run killed with SIGKILL resumes from its last checkpoint, with nothing in its directory corrupted;
a resume goes on from the newest readable checkpoint, with its curricula, or starts over."""

from __future__ import annotations

import csv
import os
import shutil
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

import pytest
import torch

from locomotion.cli import main
from locomotion.config import read_config
from locomotion.distributed import Ranks
from locomotion.train import runner
from locomotion.train.checkpoint import latest_checkpoint, load_checkpoint, save_atomic
from locomotion.train.runner import train
from tests.conftest import logged_iterations, run_cli
from tests.train.conftest import train_request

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


@pytest.fixture(scope="module")
def short_run(tmp_path_factory, fast_task):
    """A 2-iteration run of small networks, trained in process."""
    run_dir = tmp_path_factory.mktemp("short") / "run"
    train(train_request(fast_task, run_dir))
    return run_dir


def test_resume_falls_back_past_an_unreadable_checkpoint(short_run, tmp_path, capsys):
    run_dir = tmp_path / "run"
    shutil.copytree(short_run, run_dir)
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


def test_resume_of_a_run_killed_before_its_first_checkpoint_starts_over(short_run, tmp_path, capsys):
    run_dir = tmp_path / "run"
    shutil.copytree(short_run, run_dir)
    for checkpoint in run_dir.glob("model_*.pt"):
        checkpoint.unlink()
    assert main(["train", "--resume", str(run_dir), "--iterations", "1", "--device", "cpu"]) == 0
    assert f"{run_dir} holds no checkpoint yet: starting over at iteration 0" in capsys.readouterr().out
    assert load_checkpoint(run_dir / "model_0.pt")["iter"] == 0
    assert logged_iterations(run_dir) == [0]  # the killed run's rows are gone


def test_a_resume_goes_on_with_the_checkpoint_s_curricula_and_clears_the_killed_run_s_traces(
    short_run, tmp_path, capsys, recording_writer
):
    run_dir = tmp_path / "run"
    shutil.copytree(short_run, run_dir)
    checkpoint = load_checkpoint(run_dir / "model_1.pt")
    # as if a command curriculum had moved them; go1-flat's is off, so they stay where the resume put them
    assert not read_config(run_dir / "config.json").commands.curriculum.enabled
    halved = checkpoint["curricula"]["command_ranges"] / 2
    save_atomic(checkpoint | {"curricula": {"command_ranges": halved}}, run_dir / "model_1.pt")
    (run_dir / ".model_2.pt.x1.tmp").write_bytes(b"half a checkpoint")
    resume = train_request(read_config(run_dir / "config.json"), run_dir, iterations=1, resume=True)
    train(resume)
    resumed = load_checkpoint(run_dir / "model_2.pt")
    assert resumed["iter"] == 2 and torch.equal(resumed["curricula"]["command_ranges"], halved)
    assert not list(run_dir.glob(".*.tmp"))  # the partial save of the killed run is gone
    assert recording_writer.made == [2]  # TensorBoard hides what the killed run logged from iteration 2 on
    assert f"Resuming {run_dir} from model_1.pt: iteration 2" in capsys.readouterr().out

    del resumed["curricula"]  # as checkpoints were written before they held them
    save_atomic(resumed, run_dir / "model_2.pt")
    train(resume)
    assert "model_2.pt holds no curriculum state: the curricula start over" in capsys.readouterr().out
    assert logged_iterations(run_dir) == [0, 1, 2, 3]


def test_a_resume_on_a_rank_other_than_0_restores_quietly_and_leaves_the_run_directory_alone(
    short_run, tmp_path, capsys
):
    run_dir = tmp_path / "run"
    shutil.copytree(short_run, run_dir)
    (run_dir / "model_1.pt").write_bytes(b"cut short")
    (run_dir / ".model_2.pt.x1.tmp").write_bytes(b"half a checkpoint")
    before = {p.name: p.read_bytes() for p in run_dir.iterdir() if p.is_file()}
    calls = []

    class StandInRunner:
        current_learning_iteration = 0

        def restore(self, checkpoint, path):
            device = next(iter(checkpoint["actor_state_dict"].values())).device.type
            calls.append(("restore", checkpoint["iter"], path, device))
            self.current_learning_iteration = checkpoint["iter"] + 1

        def purge_logs_from(self, iteration):
            calls.append(("purge", iteration))

    env = SimpleNamespace(
        device="meta", load_curriculum_state=lambda state: calls.append(("curricula", *state))
    )
    runner._resume(StandInRunner(), env, run_dir, Ranks(world_size=2, rank=1, local_rank=1))
    assert calls == [
        ("restore", 0, run_dir / "model_0.pt", "meta"),  # loaded onto the env's device
        ("curricula", "command_ranges"),
        ("purge", 1),
    ]
    assert capsys.readouterr().out == ""  # rank 0 alone says what it skipped and where it goes on
    # and rank 0 alone truncates metrics.csv and clears the partial saves
    assert {p.name: p.read_bytes() for p in run_dir.iterdir() if p.is_file()} == before
