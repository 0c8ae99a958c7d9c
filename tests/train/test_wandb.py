"""`train --logger wandb`, offline: the W&B run folder holds metrics.csv's scalars, the resolved
config and the checkpoints, read back from its `.wandb` file. No network. And in process, against a
stand-in for the wandb package: what `WandbSink` asks W&B for, and the errors of a missing package
or a W&B that does not start."""

from __future__ import annotations

import importlib.util
import json
import re
import struct
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from wandb.proto import wandb_internal_pb2

from locomotion.errors import UserInputError
from locomotion.train.logger import read_metrics
from locomotion.train.wandb_sink import LoggerSettings, WandbSink, new_wandb_id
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


def test_without_the_wandb_package_only_a_wandb_logger_is_refused(monkeypatch):
    real_find_spec = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name: None if name == "wandb" else real_find_spec(name)
    )
    with pytest.raises(UserInputError) as error:
        LoggerSettings(logger="wandb")
    assert str(error.value) == "--logger wandb needs the wandb package: pip install 'locomotion[wandb]'"
    assert LoggerSettings().logger == "tensorboard"  # TensorBoard needs no wandb


def test_run_ids_are_8_lowercase_letters_and_digits_drawn_anew():
    ids = {new_wandb_id() for _ in range(20)}
    assert len(ids) == 20 and all(re.fullmatch("[a-z0-9]{8}", i) for i in ids)


class StandInWandb(SimpleNamespace):
    """The parts of the wandb package that WandbSink uses, recording what it is asked."""

    class Error(Exception):
        pass

    def __init__(self, fail: str | None = None, url: str | None = None):  # url: an online run's page
        super().__init__(errors=SimpleNamespace(Error=self.Error), init_kwargs=None, fail=fail, url=url)

    @staticmethod
    def Settings(**options):  # wandb's name
        return ("Settings", options)

    def init(self, **kwargs):
        if self.fail is not None:
            raise self.Error(self.fail)
        self.init_kwargs = kwargs
        folder = kwargs["dir"] / "wandb" / "offline-run-1" / "files"
        self.run = StandInRun(id=kwargs["id"], offline=self.url is None, dir=str(folder), url=self.url)
        return self.run

    class Artifact(SimpleNamespace):
        def __init__(self, name: str, type: str):  # wandb's names
            super().__init__(name=name, type=type, files=[])

        def add_file(self, path: str) -> None:
            self.files.append(path)


class StandInRun(SimpleNamespace):
    """A W&B run that records what is logged to it, in order."""

    def __init__(self, **fields):
        super().__init__(**fields, calls=[])

    def log(self, data: dict, step: int) -> None:
        self.calls.append(("log", dict(data), step))

    def log_artifact(self, artifact, aliases: list[str]) -> None:
        self.calls.append(("artifact", artifact.name, artifact.type, artifact.files, aliases))

    def finish(self) -> None:
        self.calls.append(("finish",))


def test_the_sink_starts_the_run_s_own_w_and_b_run_and_names_where_it_is(tmp_path, monkeypatch, capsys):
    (tmp_path / "config.json").write_text(json.dumps({"name": "go1-flat"}))
    (tmp_path / "run.json").write_text(json.dumps({"algo": "ppo"}))
    settings = LoggerSettings(logger="wandb", wandb_project="p", wandb_entity="lab", wandb_id="abcd1234")
    wandb = StandInWandb()
    monkeypatch.setitem(sys.modules, "wandb", wandb)  # after the settings, which look for the real one
    WandbSink(tmp_path, settings)
    assert wandb.init_kwargs == {
        "project": "p",
        "entity": "lab",
        "id": "abcd1234",
        "name": tmp_path.name,
        "group": "go1-flat",  # runs of one task side by side
        "dir": tmp_path,
        "config": {"config": {"name": "go1-flat"}, "run": {"algo": "ppo"}},
        "resume": "allow",  # a resume goes on in the same W&B run
        "settings": ("Settings", {"silent": True, "console": "off"}),  # our progress line, not W&B's
    }
    assert (
        capsys.readouterr().out == f"W&B run abcd1234 (offline, in {tmp_path / 'wandb' / 'offline-run-1'})\n"
    )
    monkeypatch.setitem(sys.modules, "wandb", StandInWandb(url="https://wandb.ai/lab/p/runs/abcd1234"))
    WandbSink(tmp_path, settings)  # online: where to watch it
    assert capsys.readouterr().out == "W&B run abcd1234 (https://wandb.ai/lab/p/runs/abcd1234)\n"


def test_a_w_and_b_that_does_not_start_is_one_line_saying_what_to_do(tmp_path, monkeypatch):
    for name in ("config", "run"):
        (tmp_path / f"{name}.json").write_text(json.dumps({"name": "go1-flat"}))
    settings = LoggerSettings(logger="wandb")
    monkeypatch.setitem(sys.modules, "wandb", StandInWandb(fail="api key not configured\nmore detail"))
    with pytest.raises(UserInputError) as error:
        WandbSink(tmp_path, settings)
    assert str(error.value) == (
        "W&B did not start: api key not configured (run `wandb login`, or set WANDB_MODE=offline)"
    )
    monkeypatch.setitem(sys.modules, "wandb", StandInWandb(fail=""))  # an error without a message
    with pytest.raises(UserInputError, match=r"^W&B did not start: Error \(run `wandb login`"):
        WandbSink(tmp_path, settings)


def test_the_sink_logs_an_iteration_s_scalars_together_and_uploads_checkpoints_when_asked(
    tmp_path, monkeypatch
):
    for name in ("config", "run"):
        (tmp_path / f"{name}.json").write_text(json.dumps({"name": "go1-flat"}))
    wandb = StandInWandb()
    monkeypatch.setitem(sys.modules, "wandb", wandb)
    sink = WandbSink(tmp_path, LoggerSettings(wandb_id="abcd1234", wandb_checkpoints=True))
    sink.flush()  # nothing gathered: nothing logged
    sink.add_scalar("Loss/value", 1, step=3)
    sink.add_scalar("Train/mean_reward", np.float32(2.5), step=3)
    sink.flush()
    sink.flush()
    sink.save_checkpoint(tmp_path / "model_3.pt", iteration=3)
    sink.add_scalar("Loss/value", 0.5, step=4)
    sink.close()  # what is gathered goes out before the run ends
    assert wandb.run.calls == [
        ("log", {"Loss/value": 1.0, "Train/mean_reward": 2.5}, 3),
        ("artifact", "abcd1234-model", "model", [str(tmp_path / "model_3.pt")], ["latest", "iteration_3"]),
        ("log", {"Loss/value": 0.5}, 4),
        ("finish",),
    ]
    assert all(type(v) is float for v in wandb.run.calls[0][1].values())  # plain floats, not numpy's
    sink = WandbSink(tmp_path, LoggerSettings(wandb_id="abcd1234"))  # checkpoints not asked for
    sink.save_checkpoint(tmp_path / "model_3.pt", iteration=3)
    assert wandb.run.calls == []
