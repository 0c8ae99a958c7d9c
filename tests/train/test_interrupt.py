"""Ctrl-C and SIGTERM during training: the iteration under way finishes and is checkpointed, the command
that continues the run is printed, and a second Ctrl-C stops at once."""

from __future__ import annotations

import os
import signal

import pytest

from locomotion.train.checkpoint import load_checkpoint
from locomotion.train.interrupt import Interrupt, Interrupted
from tests.conftest import FAST_PPO, as_cli_settings, logged_iterations, start_cli, wait_until
from tests.train.conftest import small

FAST_TD3 = as_cli_settings(small("td3"))
TRAIN = ("train", "go1-flat", "--device", "cpu", "--num-envs", "4", "--iterations", "100000")


def _stderr(tmp_path) -> str:
    return (tmp_path / "logs" / "stderr").read_text()


@pytest.mark.parametrize(
    ("signum", "algo", "extra"),
    [(signal.SIGINT, "ppo", (*FAST_PPO, "--log-git-diff")), (signal.SIGTERM, "td3", FAST_TD3)],
    ids=["ctrl-c-ppo", "sigterm-td3"],
)
def test_a_signal_checkpoints_the_iteration_and_prints_how_to_resume(tmp_path, signum, algo, extra):
    run_dir = tmp_path / "run"
    tag = "Loss/value" if algo == "ppo" else "Perf/steps_per_s"
    process = start_cli(*TRAIN, "--algo", algo, "--run-dir", run_dir, *extra, logs=tmp_path / "logs")
    wait_until(lambda: len(logged_iterations(run_dir, tag)) >= 2, process, "iteration 1")
    process.send_signal(signum)
    assert process.wait(timeout=120) == 128 + signum

    last = logged_iterations(run_dir, tag)[-1]  # the iteration under way finished, and was logged
    checkpoint = run_dir / f"model_{last}.pt"
    name = signal.Signals(signum).name
    lines = _stderr(tmp_path).splitlines()
    assert f"{name}: stopping after this iteration, with a checkpoint (again: stop now)" in lines
    assert f"locomotion train: interrupted ({name}) after iteration {last}, saved {checkpoint}" in lines
    assert f"Continue with:  locomotion train --resume {run_dir}" in lines
    assert "Traceback" not in _stderr(tmp_path)
    assert load_checkpoint(checkpoint)["iter"] == last
    save_interval = 50 if algo == "ppo" else 100  # the defaults: only 0 and the interrupted one
    assert last < save_interval
    assert sorted(p.name for p in run_dir.glob("model_*.pt")) == sorted({"model_0.pt", checkpoint.name})
    if algo == "ppo":  # rsl_rl's diff of the code's repositories, asked for (where there is one)
        stdout = (tmp_path / "logs" / "stdout").read_text()
        assert list((run_dir / "git").glob("*.diff")) or "Could not find git repository" in stdout


def test_a_second_ctrl_c_stops_at_once_and_a_run_without_a_checkpoint_leaves_nothing(tmp_path):
    run_dir = tmp_path / "run"
    slow = ("--set", "algo.ppo.num_steps_per_env=64")  # iteration 0 takes seconds: time to press twice
    process = start_cli(*TRAIN, "--run-dir", run_dir, *FAST_PPO, *slow, logs=tmp_path / "logs")
    wait_until(lambda: any(run_dir.glob("events.out.tfevents.*")), process, "the training loop")
    process.send_signal(signal.SIGINT)
    wait_until(lambda: "stopping after this iteration" in _stderr(tmp_path), process, "the first Ctrl-C")
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=60) == 130
    assert "locomotion train: interrupted" in _stderr(tmp_path).splitlines()
    assert "saved" not in _stderr(tmp_path) and "Traceback" not in _stderr(tmp_path)
    assert not run_dir.exists()  # it failed before its first checkpoint: no folder to trip over


@pytest.fixture
def ctrl_c_heard():
    """Ctrl-C handled as in a terminal, also where the tests run as a background job, which starts
    with SIGINT ignored (and an Interrupt leaves an ignored signal ignored)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def test_the_handler_only_records_the_first_signal_and_raises_on_the_second(ctrl_c_heard):
    with Interrupt() as interrupt:
        assert not interrupt.requested
        os.kill(os.getpid(), signal.SIGTERM)
        assert interrupt.requested and interrupt.signum == signal.SIGTERM
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL  # the previous handlers are back


def test_a_signal_the_process_ignores_stays_ignored():
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)  # as in a background job
    try:
        with Interrupt() as interrupt:
            os.kill(os.getpid(), signal.SIGINT)
            assert not interrupt.requested
    finally:
        signal.signal(signal.SIGINT, previous)


def test_the_stop_names_its_signal_and_iteration_and_has_no_checkpoint_until_one_is_saved():
    stop = Interrupted(3, signal.SIGTERM)
    assert str(stop) == "stopped by SIGTERM after iteration 3"  # what a caller of `train` sees
    assert (stop.iteration, stop.signum, stop.signal_name, stop.checkpoint) == (
        3,
        signal.SIGTERM,
        "SIGTERM",
        None,
    )
