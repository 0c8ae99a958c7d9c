"""A training run killed with SIGKILL at five different moments and resumed after each kill ends as an
uninterrupted run ends that stopped and resumed at the same checkpoints: the same weights, every
checkpoint whole, one row per iteration in metrics.csv and one point per iteration in TensorBoard.

CPU runs are deterministic (one torch thread), so the weights must be equal, not close.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable
from pathlib import Path

import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from locomotion.cli import main
from locomotion.train.checkpoint import checkpoints, load_checkpoint
from tests.conftest import FAST_PPO, logged_iterations, start_cli, wait_until

SETTINGS = ("--device", "cpu", "--num-envs", "4", *FAST_PPO, "--set", "algo.ppo.save_interval=2")
FINAL = 12  # the iteration the run ends after, unless the kills came later


def _row(offset: int) -> Callable[[Path, int, Path], bool]:
    """Kill once metrics.csv has the row of the attempt's `offset`-th iteration (a checkpoint may
    or may not have followed it)."""
    return lambda run_dir, start, logs: start + offset in logged_iterations(run_dir)


def _checkpoint_after(offset: int) -> Callable[[Path, int, Path], bool]:
    """Kill right after a new checkpoint at or beyond the attempt's `offset`-th iteration."""
    return lambda run_dir, start, logs: any(
        load_checkpoint(p)["iter"] >= start + offset for p in checkpoints(run_dir)[:1]
    )


KILLS = [  # when each attempt is killed, from the files it wrote so far
    ("before the first checkpoint", lambda run_dir, start, logs: (run_dir / "config.json").exists()),
    ("after an iteration's log", _row(1)),
    ("right after a checkpoint", _checkpoint_after(2)),
    ("while the resume starts", lambda run_dir, start, logs: "Resuming" in (logs / "stdout").read_text()),
    ("in the middle of a run", _row(3)),
]


def _start(run_dir: Path) -> int:
    """The iteration a resume of `run_dir` starts at: after its newest checkpoint, or 0."""
    newest = checkpoints(run_dir)[:1]
    return load_checkpoint(newest[0])["iter"] + 1 if newest else 0


@pytest.fixture
def one_thread(monkeypatch):
    """One torch thread here and in the processes started: the same sums in the same order."""
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_a_run_killed_five_times_ends_as_an_uninterrupted_one(tmp_path, one_thread, capsys):
    run_dir = tmp_path / "killed"
    starts = []  # the iteration each attempt began at
    for k, (moment, ready) in enumerate(KILLS):
        start = _start(run_dir)
        starts.append(start)
        first = ("train", "go1-flat", "--run-dir", run_dir) if not (run_dir / "config.json").exists() else ()
        command = first or ("train", "--resume", run_dir)
        logs = tmp_path / f"logs_{k}"
        process = start_cli(
            *command, *SETTINGS[: 4 if not first else None], "--iterations", "100000", logs=logs
        )
        wait_until(lambda: ready(run_dir, start, logs), process, moment)  # noqa: B023  (called at once)
        os.kill(process.pid, signal.SIGKILL)
        process.wait()
        for path in checkpoints(run_dir):  # a kill never leaves a torn checkpoint
            load_checkpoint(path)
    start = _start(run_dir)
    starts.append(start)
    final = max(FINAL, start + 1)  # on a loaded machine the kills may land after iteration FINAL
    done = start_cli("train", "--resume", run_dir, "--iterations", final + 1 - start, logs=tmp_path / "logs")
    assert done.wait(timeout=300) == 0, (tmp_path / "logs" / "stderr").read_text()
    assert f"iteration {start}" in (tmp_path / "logs" / "stdout").read_text()  # the counter went on

    # The same stops and resumes, without kills, in this process.
    reference = tmp_path / "reference"
    stops = sorted(set(starts[1:]) - {0})  # resumed at these iterations
    assert (
        main(["train", "go1-flat", "--run-dir", str(reference), *SETTINGS, "--iterations", str(stops[0])])
        == 0
    )
    for begin, end in zip(stops, [*stops[1:], final + 1], strict=True):
        assert (
            main(["train", "--resume", str(reference), *SETTINGS[:4], "--iterations", str(end - begin)]) == 0
        )
    capsys.readouterr()

    killed, clean = (
        load_checkpoint(run_dir / f"model_{final}.pt"),
        load_checkpoint(reference / f"model_{final}.pt"),
    )
    assert killed["iter"] == clean["iter"] == final
    for part in ("actor_state_dict", "critic_state_dict"):
        for name, tensor in clean[part].items():
            assert torch.equal(killed[part][name], tensor), (part, name)
    for a, b in zip(
        killed["optimizer_state_dict"]["state"].values(),
        clean["optimizer_state_dict"]["state"].values(),
        strict=True,
    ):
        assert all(torch.equal(a[key], b[key]) for key in b)

    for path in checkpoints(run_dir):
        load_checkpoint(path)
    assert not list(run_dir.glob(".*.tmp"))
    assert logged_iterations(run_dir) == list(range(final + 1))  # none missing, none twice
    events = EventAccumulator(str(run_dir))
    events.Reload()
    assert [e.step for e in events.Scalars("Loss/value")] == list(range(final + 1))
