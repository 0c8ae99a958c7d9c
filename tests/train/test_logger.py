"""The run's logs across a kill: metrics.csv trimmed to the checkpoint a resume starts from, and
TensorBoard told to hide the steps the killed run logged after it."""

from __future__ import annotations

import time

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from locomotion.train.logger import METRICS_CSV, RunWriter, truncate_metrics


def test_truncation_keeps_the_rows_up_to_the_checkpoint_and_drops_a_torn_last_line(tmp_path):
    header = "iteration,wall_time_s,tag,value\n"
    rows = "0,1.0,Loss/value,0.5\n1,2.0,Loss/value,0.4\n2,3.0,Loss/value,0.3\n3,4.0,Loss/val"
    (tmp_path / METRICS_CSV).write_text(header + rows)
    truncate_metrics(tmp_path, 1)
    assert (tmp_path / METRICS_CSV).read_text() == header + "0,1.0,Loss/value,0.5\n1,2.0,Loss/value,0.4\n"
    truncate_metrics(tmp_path, -1)  # a run that starts over
    assert (tmp_path / METRICS_CSV).read_text() == header
    assert sorted(p.name for p in tmp_path.iterdir()) == [METRICS_CSV]  # replaced whole, no temporary left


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
