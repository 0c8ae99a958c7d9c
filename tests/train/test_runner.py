"""`train` in process, as the CLI calls it: what a new run's directory holds, a seed that reproduces
its policy, a time budget counted in minutes from the start, a signal's checkpoint (resumes:
test_resume.py)."""

from __future__ import annotations

import json
import signal
import sys
import time
from types import SimpleNamespace

import pytest
import torch

from locomotion.config import load_task, read_config
from locomotion.distributed import Ranks
from locomotion.env.env import LocomotionEnv
from locomotion.train import runner
from locomotion.train.checkpoint import load_checkpoint
from locomotion.train.interrupt import Interrupt, Interrupted
from locomotion.train.on_policy import OnPolicyRunner
from locomotion.train.runner import train
from tests.train.conftest import small, train_request


def test_a_new_run_holds_its_task_its_run_info_and_a_checkpoint_per_iteration(
    fast_task, tmp_path, monkeypatch, capsys
):
    monkeypatch.setattr(sys.stdout, "isatty", lambda: True)  # the progress line is redrawn in place
    envs = []

    class RecordedEnv(LocomotionEnv):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            envs.append(self)

    monkeypatch.setattr(runner, "LocomotionEnv", RecordedEnv)
    run_dir = tmp_path / "run"
    assert train(train_request(fast_task, run_dir, seed=3)) == run_dir / "model_1.pt"
    (env,) = envs
    assert env.generator.initial_seed() == 3  # the run's seed draws its envs' commands and randomization
    run_info = (run_dir / "run.json").read_text()
    assert run_info == json.dumps(json.loads(run_info), indent=2) + "\n"  # indented, for a person to read
    assert json.loads(run_info) == {
        "algo": "ppo",
        "task": "go1-flat",
        "seed": 3,
        "num_envs": 8,
        "world_size": 1,
        "device": "cpu",
        "graph": False,  # CUDA graphs only on CUDA
        "logging": {
            "logger": "tensorboard",
            "wandb_project": "locomotion",
            "wandb_entity": None,
            "wandb_checkpoints": False,
            "wandb_id": None,
        },
    }
    assert read_config(run_dir / "config.json") == fast_task
    assert [load_checkpoint(run_dir / f"model_{i}.pt")["iter"] for i in (0, 1)] == [0, 1]
    out = capsys.readouterr().out
    assert out.startswith("\r[go1-flat] it 1/2 ") and out.endswith(" ETA 0:00\n")  # the shell's prompt below


def test_the_same_seed_trains_the_same_policy_whatever_came_before(fast_task, tmp_path):
    weights = []
    for i, seed in enumerate((0, 0, 1)):
        torch.manual_seed(100 + i)  # the global generator's state before a run must not matter
        checkpoint = train(train_request(fast_task, tmp_path / f"run{i}", seed=seed, iterations=1))
        weights.append(load_checkpoint(checkpoint)["actor_state_dict"]["mlp.0.weight"])
    assert torch.equal(weights[0], weights[1]) and not torch.equal(weights[0], weights[2])


@pytest.mark.parametrize(
    ("budget_left_s", "iterations", "last"), [(-1, None, 0), (8, 2, 1)], ids=["ran-out", "time-left"]
)
def test_a_minutes_budget_counts_from_the_start(
    fast_task, tmp_path, monkeypatch, recording_writer, budget_left_s, iterations, last
):
    """A 10-minute budget whose deadline the runner's clock puts `budget_left_s` seconds after the
    runner sets it (10 minutes back): one already spent stops PPO after its first iteration, which is
    saved, in a run with no iteration count (`train --minutes` alone); one with time left lets a run
    of 2 iterations finish them."""
    monkeypatch.setattr(
        runner, "time", SimpleNamespace(monotonic=lambda: time.monotonic() - 600 + budget_left_s)
    )
    run_dir = tmp_path / "run"
    request = train_request(fast_task, run_dir, minutes=10.0, iterations=iterations)
    assert train(request) == run_dir / f"model_{last}.pt"
    assert sorted(p.name for p in run_dir.glob("model_*.pt")) == [f"model_{i}.pt" for i in range(last + 1)]
    assert load_checkpoint(run_dir / f"model_{last}.pt")["iter"] == last
    # Stopped once: by the runner when the budget stopped the loop, else by the loop itself.
    assert recording_writer.stops == 1


class SignalledAtStart(Interrupt):
    """An Interrupt that heard SIGTERM before the first iteration."""

    def __init__(self) -> None:
        super().__init__()
        self.signum = signal.SIGTERM


@pytest.mark.parametrize("algo", ["ppo", "td3"])
def test_a_signal_stops_after_the_iteration_and_names_its_checkpoint(
    fast_task, tmp_path, monkeypatch, recording_writer, algo
):
    monkeypatch.setattr(runner, "Interrupt", SignalledAtStart)
    run_dir = tmp_path / "run"
    task = fast_task if algo == "ppo" else load_task("go1-flat", small("td3"))
    with pytest.raises(Interrupted) as stop:
        train(train_request(task, run_dir, iterations=5, algo=algo))
    assert (stop.value.iteration, stop.value.signum) == (0, signal.SIGTERM)
    assert stop.value.checkpoint == run_dir / "model_0.pt"
    assert load_checkpoint(run_dir / "model_0.pt")["iter"] == 0
    assert [p.name for p in run_dir.iterdir() if p.name.startswith("model_")] == ["model_0.pt"]  # saved once
    assert recording_writer.stops == 1


def test_train_asks_the_loop_for_random_first_episode_lengths(fast_task, tmp_path, monkeypatch):
    """So that the envs' timeouts spread over the run instead of all falling at once (the spreading
    itself: test_on_policy.py)."""
    asked = []
    learn = OnPolicyRunner.learn

    def recording_learn(self, *args, **options):
        asked.append(options.get("init_at_random_ep_len"))
        return learn(self, *args, **options)

    monkeypatch.setattr(OnPolicyRunner, "learn", recording_learn)
    train(train_request(fast_task, tmp_path / "run", iterations=1))
    assert asked == [True]


def test_a_run_that_fails_before_its_first_checkpoint_leaves_no_folder_and_a_resume_keeps_its_run(
    fast_task, tmp_path, monkeypatch
):
    run_dir = tmp_path / "run"
    train(train_request(fast_task, run_dir, iterations=1))
    kept = sorted(p.name for p in run_dir.iterdir())

    def diverging(self, iterations, **options):
        raise RuntimeError("diverged")

    monkeypatch.setattr(OnPolicyRunner, "learn", diverging)
    new_run = tmp_path / "new"
    with pytest.raises(RuntimeError, match="diverged"):
        train(train_request(fast_task, new_run))
    assert not new_run.exists()  # nothing to trip over when the user tries again
    with pytest.raises(RuntimeError, match="diverged"):
        train(train_request(fast_task, run_dir, resume=True))
    assert sorted(p.name for p in run_dir.iterdir()) == kept  # a resumed run's folder is never removed


def test_a_rank_other_than_0_trains_but_leaves_the_run_directory_to_rank_0(fast_task, tmp_path, monkeypatch):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "run.json").write_text("rank 0's")
    monkeypatch.setattr(runner, "ranks", lambda: Ranks(world_size=2, rank=1, local_rank=1))
    learned = []
    monkeypatch.setattr(
        OnPolicyRunner, "learn", lambda self, iterations, **options: learned.append(iterations)
    )
    assert train(train_request(fast_task, run_dir)) is None  # only rank 0 reports a checkpoint
    assert learned == [2]
    assert [p.name for p in run_dir.iterdir()] == ["run.json"]
    assert (run_dir / "run.json").read_text() == "rank 0's"

    def failing(self, iterations, **options):  # rank 0 writes on while this rank fails
        (run_dir / "config.json").write_text("rank 0's")
        raise RuntimeError("diverged")

    monkeypatch.setattr(OnPolicyRunner, "learn", failing)
    with pytest.raises(RuntimeError, match="diverged"):
        train(train_request(fast_task, run_dir))
    # what rank 0 wrote stays: cleaning up is rank 0's, not this rank's
    assert sorted(p.name for p in run_dir.iterdir()) == ["config.json", "run.json"]

    def signalled(self, iterations, **options):
        raise Interrupted(0, signal.SIGTERM)

    monkeypatch.setattr(OnPolicyRunner, "learn", signalled)
    with pytest.raises(Interrupted) as stop:
        train(train_request(fast_task, run_dir))
    assert stop.value.checkpoint is None  # rank 0 saves and names the checkpoint
    assert sorted(p.name for p in run_dir.iterdir()) == ["config.json", "run.json"]


@pytest.mark.parametrize("log_git_diff", [True, False])
def test_the_code_s_git_state_is_logged_only_when_asked(fast_task, tmp_path, capsys, log_git_diff):
    run_dir = tmp_path / "run"
    train(train_request(fast_task, run_dir, iterations=1, log_git_diff=log_git_diff))
    # rsl_rl writes git/<repo>.diff, or says why not where the code is not in a git checkout
    logged = (
        bool(list((run_dir / "git").glob("*.diff")))
        or "Could not find git repository" in capsys.readouterr().out
    )
    assert logged == log_git_diff
