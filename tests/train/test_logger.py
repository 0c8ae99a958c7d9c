"""The run's logs: metrics.csv and TensorBoard or W&B, each scalar once, a clock that goes on after a
resume, metrics.csv trimmed to the checkpoint a resume starts from, and TensorBoard told to hide the
steps the killed run logged after it."""

from __future__ import annotations

import io
import json
import sys
import time
from types import SimpleNamespace

import pytest
import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

import locomotion.train.logger
from locomotion.train.logger import (
    METRICS_CSV,
    BudgetReached,
    EpisodeReturns,
    ProgressLogger,
    RunWriter,
    logger_settings,
    read_metrics,
    truncate_metrics,
)
from locomotion.train.wandb_sink import LoggerSettings


def logger_clock(monkeypatch, now: list[float]) -> None:
    """The logger module's clock reads `now[0]`; other modules (TensorBoard's threads) keep time's."""
    monkeypatch.setattr(locomotion.train.logger, "time", SimpleNamespace(monotonic=lambda: now[0]))


def _scalar_tags(run_dir) -> list[str]:
    events = EventAccumulator(str(run_dir))
    events.Reload()
    return events.Tags()["scalars"]


def test_the_csv_and_tensorboard_get_each_scalar_and_the_clock_goes_on_from_the_killed_run(
    tmp_path, monkeypatch
):
    now = [5000.0]
    logger_clock(monkeypatch, now)
    (tmp_path / METRICS_CSV).write_text("iteration,wall_time_s,tag,value\n4,100.000,Loss/value,0.5\n")
    writer = RunWriter(str(tmp_path), purge_step=5)
    now[0] += 2.5
    writer.add_scalar("Loss/value", 0.25, 5)
    writer.add_scalar("Train/mean_reward/time", 7.0, 5)  # rsl_rl's copy indexed by wall-clock seconds
    writer.save_model(str(tmp_path / "model_5.pt"), 5)  # nothing to upload without W&B
    writer.end_iteration()
    writer.stop()
    series = read_metrics(tmp_path)
    assert list(series) == ["Loss/value"]  # one header, and no wall-clock copies
    [(iteration, wall_time, value)] = series["Loss/value"][1:]
    assert (iteration, value) == (5, 0.25)
    assert wall_time == 102.5  # training time: the downtime since the kill is left out
    assert _scalar_tags(tmp_path) == ["Loss/value"]


def test_a_new_run_s_clock_starts_at_zero_as_does_one_resumed_before_it_logged(tmp_path, monkeypatch):
    now = [5000.0]
    logger_clock(monkeypatch, now)
    for run_dir, csv_before in (
        (tmp_path / "new", None),
        (tmp_path / "resumed", "iteration,wall_time_s,tag,value\n"),
    ):
        run_dir.mkdir()
        if csv_before is not None:
            (run_dir / METRICS_CSV).write_text(csv_before)  # what truncation leaves of a run killed early
        writer = RunWriter(str(run_dir))
        now[0] += 2.5
        writer.add_scalar("Loss/value", 0.5, 0)
        writer.stop()
        [(_, wall_time, _)] = read_metrics(run_dir)["Loss/value"]
        assert wall_time == 2.5, run_dir.name


def test_a_w_and_b_run_s_writer_hands_w_and_b_its_scalars_and_checkpoints(tmp_path, monkeypatch):
    made = []

    class RecordingSink:
        """Stands in for WandbSink: what the writer hands to W&B."""

        def __init__(self, run_dir, settings):
            self.made_with, self.scalars, self.checkpoints, self.closed = (run_dir, settings), [], [], False
            made.append(self)

        def add_scalar(self, tag, value, step):
            self.scalars.append((tag, value, step))

        def flush(self):
            pass

        def save_checkpoint(self, path, iteration):
            self.checkpoints.append((path, iteration))

        def close(self):
            self.closed = True

    monkeypatch.setattr(locomotion.train.logger, "WandbSink", RecordingSink)
    logging = {"logger": "wandb", "wandb_checkpoints": True, "wandb_id": "abcd1234"}
    (tmp_path / "run.json").write_text(json.dumps({"logging": logging}))
    writer = RunWriter(str(tmp_path))
    writer.add_scalar("Loss/value", 0.5, 3)
    writer.save_model(str(tmp_path / "model_3.pt"), 3)
    writer.stop()
    [sink] = made
    assert sink.made_with == (tmp_path, LoggerSettings(**logging))
    assert sink.scalars == [("Loss/value", 0.5, 3)]
    assert sink.checkpoints == [(tmp_path / "model_3.pt", 3)] and sink.closed
    assert not list(tmp_path.glob("events.out.tfevents.*"))  # W&B instead of TensorBoard
    assert list(read_metrics(tmp_path)) == ["Loss/value"]  # and the CSV either way


def test_a_run_from_before_the_logger_choice_logs_to_tensorboard(tmp_path):
    assert logger_settings(tmp_path) == LoggerSettings()  # no run.json yet
    (tmp_path / "run.json").write_text(json.dumps({"algo": "ppo"}))  # one without "logging"
    assert logger_settings(tmp_path) == LoggerSettings(logger="tensorboard")


def test_the_budget_s_stop_names_its_iteration():
    stop = BudgetReached(7)
    assert (str(stop), stop.iteration) == ("the time budget ran out after iteration 7", 7)


def test_truncation_keeps_the_rows_up_to_the_checkpoint_and_drops_a_torn_last_line(tmp_path):
    header = "iteration,wall_time_s,tag,value\n"
    rows = "0,1.0,Loss/value,0.5\n1,2.0,Loss/value,0.4\n2,3.0,Loss/value,0.3\n3,4.0,Loss/val"
    (tmp_path / METRICS_CSV).write_text(header + rows)
    truncate_metrics(tmp_path, 1)
    assert (tmp_path / METRICS_CSV).read_text() == header + "0,1.0,Loss/value,0.5\n1,2.0,Loss/value,0.4\n"
    truncate_metrics(tmp_path, -1)  # a run that starts over
    assert (tmp_path / METRICS_CSV).read_text() == header
    assert sorted(p.name for p in tmp_path.iterdir()) == [METRICS_CSV]  # replaced whole, no temporary left
    (tmp_path / METRICS_CSV).write_text("")  # killed before its header was written
    truncate_metrics(tmp_path, 1)
    assert (tmp_path / METRICS_CSV).read_text() == ""


def test_a_resumed_writer_hides_the_steps_a_killed_run_logged_after_its_checkpoint(tmp_path):
    killed = RunWriter(str(tmp_path))
    for step in range(4):  # the checkpoint was after step 1; steps 2 and 3 are lost work
        killed.add_scalar("Loss/value", 10.0 + step, step)
        killed.end_iteration()
    killed.stop()
    time.sleep(1.1)  # event files are named by the second they were made in, and read in that order
    resumed = RunWriter(str(tmp_path), purge_step=2)
    for step in (2, 3, 4):
        resumed.add_scalar("Loss/value", 20.0 + step, step)
        resumed.end_iteration()
    resumed.stop()
    events = EventAccumulator(str(tmp_path))
    events.Reload()
    assert [(e.step, e.value) for e in events.Scalars("Loss/value")] == [
        (0, 10.0),
        (1, 11.0),
        (2, 22.0),
        (3, 23.0),
        (4, 24.0),
    ]


def test_episode_returns_sum_each_env_s_episode_and_report_the_ended_ones_once():
    F, T = False, True
    returns = EpisodeReturns(3, "cpu")
    returns.step(torch.tensor([1.0, 2.0, 3.0]), torch.tensor([F, T, F]))  # env 1 ends: return 2, 1 step
    returns.step(torch.tensor([0.5, 1.0, -1.0]), torch.tensor([T, F, T]))  # 0 and 2: 1.5 and 2, 2 steps
    # 3 episodes ended: returns (2 + 1.5 + 2) / 3, lengths (1 + 2 + 2) / 3; step means (2 + 1/6) / 2
    expected = {
        "Train/mean_step_reward": 13 / 12,
        "Train/mean_reward": 5.5 / 3,
        "Train/mean_episode_length": 5 / 3,
    }
    assert returns.read() == pytest.approx(expected)
    returns.step(torch.ones(3), torch.tensor([F, F, F]))  # none ends: no episode means
    assert returns.read() == pytest.approx({"Train/mean_step_reward": 1.0})
    returns.step(torch.tensor([0.0, 4.0, 0.0]), torch.tensor([F, T, F]))  # env 1: 1 + 1 + 4 over 3 steps
    expected = {"Train/mean_step_reward": 4 / 3, "Train/mean_reward": 6.0, "Train/mean_episode_length": 3.0}
    assert returns.read() == pytest.approx(expected)
    assert returns.read() == {}  # nothing since the last read


def progress_logger(monkeypatch, now: list[float], deadline=None, interactive=False) -> ProgressLogger:
    """A ProgressLogger of 8 envs × 4 steps on each of 2 ranks, without a writer, on a clock the test
    moves, printing to a terminal or not; 50 s trained so far, mean reward 1.5."""
    logger_clock(monkeypatch, now)
    monkeypatch.setattr(sys.stdout, "isatty", lambda: interactive)
    logger = ProgressLogger(
        log_dir=None,
        cfg={"num_steps_per_env": 4, "algorithm": {}},
        env_cfg={},
        num_envs=8,
        is_distributed=True,
        gpu_world_size=2,
        gpu_global_rank=0,
        device="cpu",
        task_name="go1-flat",
        deadline=deadline,
        interrupt=None,
        log_git_diff=False,
    )
    logger.tot_time, logger._mean_reward = 50.0, 1.5
    return logger


def test_each_iteration_logs_its_scalars_losses_and_rates_and_counts_every_rank_s_steps(monkeypatch, capsys):
    logger = progress_logger(monkeypatch, [100.0])
    logged, ended = [], []
    logger.writer = SimpleNamespace(
        add_scalar=lambda *row: logged.append(row), end_iteration=lambda: ended.append(1)
    )
    logger.tot_time = 0.0
    for it, scalars in ((0, {"Train/mean_reward": 3.0}), (1, {})):
        logger.log(it, 0, 2, 0.03, 0.01, {"value": 0.5}, 1e-3, torch.tensor([0.5, 1.5]), scalars)
    # 4 steps × 8 envs × 2 ranks = 64 steps an iteration, in 0.03 s of collection and 0.01 s of learning
    assert (logger.tot_timesteps, logger.tot_time) == (128, pytest.approx(0.08))
    first = {tag: value for tag, value, step in logged if step == 0}
    assert first == pytest.approx(
        {
            "Train/mean_reward": 3.0,
            "Loss/value": 0.5,
            "Loss/learning_rate": 1e-3,
            "Policy/mean_std": 1.0,
            "Perf/total_fps": 1600,
            "Perf/collection_time": 0.03,
            "Perf/learning_time": 0.01,
            "Perf/steps_per_s": 1600.0,
            "Perf/collection_steps_per_s": 64 / 0.03,
        }
    )
    assert len(ended) == 2  # the writer is flushed once an iteration
    last_line = capsys.readouterr().out.splitlines()[-1]
    assert "|     1.6k steps/s  reward     3.00" in last_line  # no episode ended: the last mean reward

    logger = progress_logger(monkeypatch, [100.0], deadline=100.0)  # the deadline, to the tick
    with pytest.raises(BudgetReached):
        logger.log(5, 0, 10, 0.03, 0.01, {"value": 0.5}, 1e-3, torch.ones(1), {})


def test_the_progress_line_shows_the_iteration_rate_reward_and_eta(monkeypatch, capsys):
    now = [100.0]
    logger = progress_logger(monkeypatch, now)
    logger._print_progress(4, 0, 10, 123_456.0)  # 5 of 10 done in 50 s: 50 s to go
    bar = "#" * 10 + "." * 10
    assert (
        capsys.readouterr().out == f"[go1-flat] it 5/10 |{bar}|   123.5k steps/s  reward     1.50  ETA 0:50\n"
    )

    logger = progress_logger(monkeypatch, now)
    logger._print_progress(4, 3, 10, 123_456.0)  # resumed at 3: 2 of 7 done in 50 s, 125 s to go
    bar = "#" * 6 + "." * 14
    assert (
        capsys.readouterr().out == f"[go1-flat] it 5/10 |{bar}|   123.5k steps/s  reward     1.50  ETA 2:05\n"
    )

    logger = progress_logger(monkeypatch, now, deadline=190.0)  # a budget: 90 s left after 50 s trained
    logger._mean_reward = None  # no episode has ended yet
    logger._print_progress(4, 0, 10, 2_000.0)
    bar = "#" * 7 + "." * 13  # 50 / (50 + 90) of the time
    assert capsys.readouterr().out == f"[go1-flat] it 4 |{bar}|     2.0k steps/s  reward        -  ETA 1:30\n"

    logger = progress_logger(monkeypatch, now, deadline=150.0)  # as much time left as trained
    logger._print_progress(4, 0, 10, 2_000.0)
    assert f"|{'#' * 10}{'.' * 10}|" in capsys.readouterr().out

    logger = progress_logger(monkeypatch, now, deadline=95.0)  # past it: the iteration under way finishes
    logger._print_progress(5, 0, 10, 2_000.0)
    assert capsys.readouterr().out.endswith(f"|{'#' * 20}|     2.0k steps/s  reward     1.50  ETA 0:00\n")
    logger.tot_time = 0.0  # a budget spent before any iteration took time: full, not 0 / 0
    logger._print_progress(0, 0, 10, 2_000.0)
    assert f"|{'#' * 20}|" in capsys.readouterr().out

    logger = progress_logger(monkeypatch, now, interactive=True)  # a terminal: one line, redrawn
    logger._print_progress(4, 0, 10, 123_456.0)
    bar = "#" * 10 + "." * 10
    assert (
        capsys.readouterr().out == f"\r[go1-flat] it 5/10 |{bar}|   123.5k steps/s  reward     1.50  ETA 0:50"
    )


@pytest.mark.parametrize("interactive", [False, True])
def test_the_progress_line_reaches_a_buffered_stdout_at_once(monkeypatch, interactive):
    """Flushed, not left in the buffer of a stdout that is a file or a pipe (`| tee`)."""
    written = io.BytesIO()
    monkeypatch.setattr(sys, "stdout", io.TextIOWrapper(written, encoding="utf-8"))
    logger = progress_logger(monkeypatch, [100.0], interactive=interactive)
    logger._print_progress(4, 0, 10, 123_456.0)
    assert b"[go1-flat] it 5/10 |" in written.getvalue()


def test_the_progress_line_is_printed_every_10_s_and_at_the_first_and_last_iteration(monkeypatch, capsys):
    now = [100.0]
    logger = progress_logger(monkeypatch, now)
    printed = []
    for it, now[0] in ((0, 100.0), (1, 105.0), (2, 109.9), (3, 110.0), (4, 115.0), (9, 116.0)):
        logger._print_progress(it, 0, 10, 1000.0)
        if capsys.readouterr().out:
            printed.append(it)
    assert printed == [0, 3, 9]  # the first, 10 s after it, and the last
