"""`train --logger wandb`, offline: the W&B run folder holds metrics.csv's scalars, the resolved
config and the checkpoints, read back from its `.wandb` file. No network."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import pytest
from wandb.proto import wandb_internal_pb2

from locomotion.train.logger import read_metrics
from tests.conftest import FAST_PPO, run_cli

OFFLINE = {"WANDB_MODE": "offline", "WANDB_SILENT": "true"}


def wandb_records(path: Path) -> list[wandb_internal_pb2.Record]:
    """The records of a W&B transaction log (`run-<id>.wandb`): a 7-byte header, then LevelDB's log
    format (32 KiB blocks of chunks: crc32, length, type; types FULL=1, FIRST=2, MIDDLE=3, LAST=4),
    each record a protobuf of the wandb package's own `Record`."""
    data, block = path.read_bytes(), 32768
    assert data[:4] == b":W&B"
    records, pending, pos = [], b"", 7
    while pos + 7 <= len(data):
        if block - pos % block < 7:  # a block's tail too short for a header is padding
            pos += block - pos % block
            continue
        _, length, kind = struct.unpack("<IHB", data[pos : pos + 7])
        chunk, pos = data[pos + 7 : pos + 7 + length], pos + 7 + length
        if kind == 0:
            continue
        pending = chunk if kind in (1, 2) else pending + chunk
        if kind in (1, 4):
            records.append(wandb_internal_pb2.Record.FromString(pending))
    return records


@pytest.fixture(scope="module")
def wandb_run(tmp_path_factory) -> Path:
    run_dir = tmp_path_factory.mktemp("wandb") / "run"
    result = run_cli(
        *(
            "train",
            "go1-flat",
            "--device",
            "cpu",
            "--num-envs",
            "8",
            "--iterations",
            "2",
            "--run-dir",
            run_dir,
        ),
        *("--logger", "wandb", "--wandb-project", "tests", "--wandb-checkpoints", *FAST_PPO),
        env=OFFLINE,
    )
    assert result.returncode == 0, result.stderr
    assert "W&B run" in result.stdout and "offline" in result.stdout
    return run_dir


def test_the_offline_run_holds_the_scalars_config_and_checkpoints(wandb_run):
    info = json.loads((wandb_run / "run.json").read_text())["logging"]
    assert info["logger"] == "wandb" and info["wandb_project"] == "tests"
    (log,) = wandb_run.glob(f"wandb/offline-run-*-{info['wandb_id']}/run-{info['wandb_id']}.wandb")
    records = wandb_records(log)
    history = {}  # step -> {tag: value}
    for record in records:
        if record.WhichOneof("record_type") == "history":
            items = {item.key or "/".join(item.nested_key): item.value_json for item in record.history.item}
            history[record.history.step.num] = {
                k: json.loads(v)
                for k, v in items.items()
                if not k.startswith("_")  # W&B's own: _step, ...
            }
    csv = read_metrics(wandb_run)
    assert set(history) == {0, 1}
    assert set(history[0]) == set(csv)  # the same tags as metrics.csv
    for tag, rows in csv.items():
        for iteration, _, value in rows:
            assert history[iteration][tag] == pytest.approx(value, rel=1e-5), tag
    (run,) = [r.run for r in records if r.WhichOneof("record_type") == "run"]
    assert run.project == "tests" and run.run_id == info["wandb_id"] and run.display_name == "run"
    config = {u.key: json.loads(u.value_json) for u in run.config.update}
    assert config["config"] == json.loads((wandb_run / "config.json").read_text())
    assert config["run"]["algo"] == "ppo"
    artifacts = [r.artifact for r in records if r.WhichOneof("record_type") == "artifact"]
    assert [a.type for a in artifacts] == ["model", "model"]
    assert [sorted(a.aliases) for a in artifacts] == [["iteration_0", "latest"], ["iteration_1", "latest"]]
    assert not list(wandb_run.glob("events.out.tfevents*"))  # W&B instead of TensorBoard


@pytest.mark.parametrize(
    ("words", "message"),
    [
        (["--wandb-project", "p"], "--wandb-project needs --logger wandb"),
        (["--logger", "neptune"], "invalid choice: 'neptune'"),
    ],
)
def test_bad_logger_options_are_one_line(tmp_path, words, message):
    run_dir = tmp_path / "run"
    result = run_cli("train", "go1-flat", "--device", "cpu", "--run-dir", run_dir, *words, env=OFFLINE)
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and not run_dir.exists()


def test_a_resume_keeps_the_runs_own_logger(wandb_run):
    result = run_cli("train", "--resume", wandb_run, "--logger", "tensorboard", env=OFFLINE)
    assert result.returncode == 2 and "logs as its run.json says" in result.stderr, result.stderr
