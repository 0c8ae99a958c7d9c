"""Checkpoints: a run's listed newest first, loaded safely or refused in one line; their meta
(`CheckpointMeta`) written as plain data, read back checked, and format 1 (before the spec was kept)
upgraded on read; the partial saves a kill leaves are cleared."""

from __future__ import annotations

import copy
import functools
import zipfile

import pytest
import torch

from locomotion.config import SafetyConfig
from locomotion.deploy import Safety, read_spec
from locomotion.errors import UserInputError
from locomotion.export import export
from locomotion.policy import bundled_policy
from locomotion.train.checkpoint import (
    CHECKPOINT_FORMAT,
    CheckpointMeta,
    checkpoints,
    iteration_of,
    latest_checkpoint,
    load_checkpoint,
    newest_readable_checkpoint,
    remove_partial_saves,
    restore_state,
    save_atomic,
)
from tests.conftest import RunsCode
from tests.train.conftest import unlink_failing


def raw_checkpoint(path) -> dict:
    return torch.load(path, weights_only=True)


@functools.cache
def _saved_checkpoint() -> dict:
    path = bundled_policy("go1-flat")
    return raw_checkpoint(path) | {"meta": load_checkpoint(path)["meta"].to_dict()}


@pytest.fixture
def saved_checkpoint() -> dict:
    """The bundled go1-flat policy's checkpoint as this format saves it (its format-1 meta upgraded),
    a copy of its own for each test."""
    return copy.deepcopy(_saved_checkpoint())


def test_a_run_s_checkpoints_are_listed_newest_first_by_iteration(tmp_path):
    for name in (
        "model_2.pt",
        "model_10.pt",
        "model_1.pt",
        "model_x.pt",
        "model_3_old.pt",
        ".model_5.pt.k2.tmp",
    ):
        (tmp_path / name).write_bytes(b"")
    assert checkpoints(tmp_path) == [tmp_path / f"model_{i}.pt" for i in (10, 2, 1)]  # 10 after 2, not before
    assert latest_checkpoint(tmp_path) == tmp_path / "model_10.pt"
    assert iteration_of(tmp_path / "model_10.pt") == 10
    empty = tmp_path / "empty"
    empty.mkdir()
    assert checkpoints(empty) == []
    with pytest.raises(UserInputError) as error:
        latest_checkpoint(empty)
    assert str(error.value) == f"No checkpoint (model_<iteration>.pt) in {empty}"


def test_the_newest_checkpoint_that_loads_is_found_with_why_newer_ones_were_skipped(
    tmp_path, saved_checkpoint
):
    assert newest_readable_checkpoint(tmp_path, "cpu") is None  # no checkpoint at all
    save_atomic(saved_checkpoint, tmp_path / "model_2.pt")
    (tmp_path / "model_3.pt").write_bytes(b"cut short")
    (tmp_path / "model_1.pt").write_bytes(b"older, never read")
    path, checkpoint, skipped = newest_readable_checkpoint(tmp_path, "meta")
    assert path == tmp_path / "model_2.pt" and checkpoint["iter"] == saved_checkpoint["iter"]
    assert checkpoint["meta"] == CheckpointMeta.from_dict(saved_checkpoint["meta"], "the bundled policy")
    assert {t.device.type for t in checkpoint["actor_state_dict"].values()} == {"meta"}  # where it was asked
    unreadable = "is not a readable checkpoint (corrupt, empty, or holding objects other than tensors"
    (skip_3,) = skipped
    assert skip_3.startswith(f"Skipped model_3.pt: {tmp_path / 'model_3.pt'} {unreadable}")
    (tmp_path / "model_2.pt").write_bytes(b"")
    (tmp_path / "model_1.pt").unlink()
    with pytest.raises(UserInputError) as error:
        newest_readable_checkpoint(tmp_path, "cpu")
    message = str(error.value)
    assert message.startswith(f"No readable checkpoint in {tmp_path}: Skipped model_3.pt: ")
    assert f"; Skipped model_2.pt: {tmp_path / 'model_2.pt'} {unreadable}" in message


def test_a_checkpoint_loads_where_asked_and_anything_else_is_one_clear_error(tmp_path, saved_checkpoint):
    path = tmp_path / "model_7.pt"
    save_atomic(saved_checkpoint, path)
    checkpoint = load_checkpoint(path, map_location="meta")
    assert {t.device.type for t in checkpoint["actor_state_dict"].values()} == {"meta"}
    assert isinstance(checkpoint["meta"], CheckpointMeta)
    loaded = load_checkpoint(path)
    assert {t.device.type for t in loaded["actor_state_dict"].values()} == {"cpu"}  # by default
    save_atomic(loaded, tmp_path / "model_8.pt")  # a loaded checkpoint saves its meta as plain data again
    assert raw_checkpoint(tmp_path / "model_8.pt")["meta"] == saved_checkpoint["meta"]
    names = ("corrupt", "foreign", "no_meta", "no_actor", "a_list")
    corrupt, foreign, no_meta, no_actor, a_list = (tmp_path / f"{name}.pt" for name in names)
    corrupt.write_bytes(b"not a zip file at all")
    torch.save({"weights": torch.zeros(3)}, foreign)
    torch.save({"actor_state_dict": {}}, no_meta)
    torch.save({"meta": saved_checkpoint["meta"]}, no_actor)
    torch.save([saved_checkpoint], a_list)
    exported, older_export = tmp_path / "policy.pt2", tmp_path / "policy.pt"
    for archive, member in ((exported, "policy/archive_format"), (older_export, "policy/code/__torch__.py")):
        with zipfile.ZipFile(archive, "w") as zip_file:
            zip_file.writestr(member, "")
    errors = {
        tmp_path: f"{tmp_path} is a directory; give a checkpoint file (model_<iteration>.pt)",
        tmp_path / "model_9.pt": f"Checkpoint not found: {tmp_path / 'model_9.pt'}",
        exported: f"{exported} is an exported policy, not a training checkpoint",
        older_export: f"{older_export} is an exported policy, not a training checkpoint",
        corrupt: f"{corrupt} is not a readable checkpoint (corrupt, empty, or holding objects other than "
        "tensors and plain data, which are never unpickled)",
        foreign: f"{foreign} is not a locomotion checkpoint (no actor_state_dict or meta)",
        no_meta: f"{no_meta} is not a locomotion checkpoint (no actor_state_dict or meta)",
        no_actor: f"{no_actor} is not a locomotion checkpoint (no actor_state_dict or meta)",
        a_list: f"{a_list} is not a locomotion checkpoint (no actor_state_dict or meta)",
    }
    for bad, message in errors.items():
        with pytest.raises(UserInputError) as error:
            load_checkpoint(str(bad))  # a path as text, as the CLI gives it
        assert str(error.value) == message


def test_the_meta_reads_back_as_written_and_holds_the_exported_spec(trained_run, tmp_path):
    raw = raw_checkpoint(trained_run / "model_1.pt")
    assert raw["meta"]["format"] == CHECKPOINT_FORMAT == 3
    meta = load_checkpoint(trained_run / "model_1.pt")["meta"]
    assert CheckpointMeta.from_dict(meta.to_dict(), "again") == meta
    assert meta.task.name == "go1-flat" and meta.algo == "ppo"
    assert meta.obs_sizes["policy"] == meta.spec.observations.size == 48
    assert meta.obs_sizes["critic"] > 48  # the privileged group too, to build a critic without an env
    export(trained_run / "model_1.pt", tmp_path)
    assert read_spec((tmp_path / "policy.json").read_text()) == meta.spec  # export writes what it holds


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda meta: meta | {"format": 4}, "is a checkpoint of format 4; this locomotion reads 3, 2 and 1"),
        (lambda meta: [meta], "is a checkpoint of format None"),
        (
            lambda meta: meta | {"task": meta["task"] | {"episode_length_s": "long"}},
            "holds no readable locomotion meta: episode_length_s: expected a number, got 'long'",
        ),
        (
            lambda meta: {k: v for k, v in meta.items() if k != "spec"},
            "holds no readable locomotion meta: 'spec'",
        ),
        (lambda meta: meta | {"obs_sizes": {"policy": "48"}}, "holds no readable locomotion meta: obs_sizes"),
    ],
)
def test_a_meta_of_another_format_or_broken_is_one_clear_error(saved_checkpoint, tmp_path, change, message):
    checkpoint = saved_checkpoint
    path = tmp_path / "model_1.pt"
    save_atomic(checkpoint | {"meta": change(checkpoint["meta"])}, path)
    with pytest.raises(UserInputError, match=f"{path}.*{message}"):
        load_checkpoint(path)


def test_a_format_1_checkpoint_reads_with_its_spec_made_from_its_robot():
    path = bundled_policy("go1-flat")
    raw = raw_checkpoint(path)["meta"]
    assert raw["format"] == 1
    meta = load_checkpoint(path)["meta"]
    assert [j.name for j in meta.spec.joints] == raw["joint_names"]
    assert [j.default_pos for j in meta.spec.joints] == raw["default_joint_pos"]
    assert meta.spec.task == meta.task.name == "go1-flat" and meta.algo == "ppo"
    assert meta.obs_sizes["policy"] == 48 and set(meta.obs_sizes) == set(meta.task.observations)
    assert CheckpointMeta.from_dict(meta.to_dict(), "upgraded") == meta  # and saves as format 3


def test_a_format_2_checkpoint_s_safety_filter_reads_without_its_braking_distance(saved_checkpoint):
    # format 2 (schema 2): a safety filter without braking_time and the one-way coast, in the task and
    # in the spec alike
    meta = saved_checkpoint["meta"]
    task = meta["task"] | {"safety": {"enabled": True, "position_alpha": 0.3, "velocity_alpha": 0.4}}
    spec = meta["spec"] | {"schema_version": 2, "safety": task["safety"]}
    read = CheckpointMeta.from_dict(meta | {"format": 2, "task": task, "spec": spec}, "format 2")
    schema_2 = {"position_alpha": 0.3, "velocity_alpha": 0.4, "braking_time": 0.0, "one_way_coast": False}
    assert read.task.safety == SafetyConfig(enabled=True, **schema_2)
    assert read.spec.safety == Safety(enabled=True, **schema_2)
    assert read.to_dict()["format"] == 3 and read.to_dict()["spec"]["schema_version"] == 3


def test_a_format_1_checkpoint_with_broken_json_is_one_clear_error(tmp_path):
    checkpoint = raw_checkpoint(bundled_policy("go1-flat"))
    path = tmp_path / "model_0.pt"
    save_atomic(checkpoint | {"meta": checkpoint["meta"] | {"obs_layout": "{"}}, path)
    with pytest.raises(UserInputError, match=f"{path} holds no readable locomotion meta: Expecting"):
        load_checkpoint(path)


def test_a_format_1_checkpoint_without_its_algorithm_is_one_clear_error(tmp_path):
    checkpoint = raw_checkpoint(bundled_policy("go1-flat"))
    path = tmp_path / "model_0.pt"
    save_atomic(checkpoint | {"meta": {k: v for k, v in checkpoint["meta"].items() if k != "algo"}}, path)
    with pytest.raises(UserInputError) as error:
        load_checkpoint(path)
    assert str(error.value) == f"{path} holds no readable locomotion meta: 'algo'"


def test_a_format_1_checkpoint_whose_robot_changed_is_refused(tmp_path):
    checkpoint = raw_checkpoint(bundled_policy("go1-flat"))
    meta = checkpoint["meta"] | {"default_joint_pos": [0.5, *checkpoint["meta"]["default_joint_pos"][1:]]}
    path = tmp_path / "model_0.pt"
    save_atomic(checkpoint | {"meta": meta}, path)
    with pytest.raises(UserInputError, match="The checkpoint's robot 'go1' has changed since training"):
        load_checkpoint(path)


def test_a_policy_of_an_unknown_algorithm_is_named_with_the_valid_ones(saved_checkpoint, tmp_path):
    format_1 = raw_checkpoint(bundled_policy("go1-flat"))
    for name, checkpoint, meta in (
        ("model_1.pt", saved_checkpoint, {"spec": saved_checkpoint["meta"]["spec"] | {"algo": "dqn"}}),
        ("model_0.pt", format_1, {"algo": "dqn"}),  # named before its spec is made from the robot
    ):
        path = tmp_path / name
        save_atomic(checkpoint | {"meta": checkpoint["meta"] | meta}, path)
        with pytest.raises(UserInputError) as error:
            load_checkpoint(path)
        assert str(error.value) == (
            f"Unknown policy type 'dqn' in checkpoint {path}. Valid types are: ['ppo', 'sac', 'td3', 'ddpg']"
        )


def test_a_spec_that_does_not_read_names_the_checkpoint_and_the_field(saved_checkpoint, tmp_path):
    path = tmp_path / "model_1.pt"
    meta = saved_checkpoint["meta"]
    save_atomic(saved_checkpoint | {"meta": meta | {"spec": meta["spec"] | {"algo": 7}}}, path)
    with pytest.raises(UserInputError) as error:
        load_checkpoint(path)
    assert (
        str(error.value)
        == f"{path} holds no readable locomotion meta: {path}: algo: expected a string, got 7"
    )


def test_restoring_goes_on_at_the_next_iteration_or_names_why_the_state_does_not_fit(
    saved_checkpoint, tmp_path
):
    path = tmp_path / "model_1.pt"
    save_atomic(saved_checkpoint, path)
    checkpoint = load_checkpoint(path)
    loaded = []
    assert restore_state(checkpoint, path, "ppo", loaded.append) == checkpoint["iter"] + 1
    assert loaded == [checkpoint]

    def misshapen(_):
        raise RuntimeError("\n  size mismatch for mlp.0.weight: [512, 48] vs [512, 45]\n  and more")

    with pytest.raises(UserInputError) as error:
        restore_state(checkpoint, path, "ppo", misshapen)
    assert str(error.value) == (
        f"Checkpoint {path} does not fit this task: size mismatch for mlp.0.weight: [512, 48] vs [512, 45]"
    )
    with pytest.raises(UserInputError, match=r"model_1.pt holds a 'ppo' policy, not SAC$"):
        restore_state(checkpoint, path, "sac", loaded.append)


def test_the_partial_saves_a_kill_left_go_and_the_checkpoints_stay(tmp_path, monkeypatch):
    for name in ("model_4.pt", ".model_5.pt.k2j4.tmp", ".metrics.csv.x81q.tmp", ".model_6.pt.gone.tmp"):
        (tmp_path / name).write_bytes(b"")
    unlink_failing(monkeypatch, {".model_6.pt.gone.tmp": FileNotFoundError("removed by another process")})
    remove_partial_saves(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".model_6.pt.gone.tmp", "model_4.pt"]


def test_a_checkpoint_never_runs_code_even_where_torch_s_safe_default_is_turned_off(tmp_path, monkeypatch):
    # torch.load then unpickles anything unless it is told weights_only=True
    monkeypatch.setenv("TORCH_FORCE_NO_WEIGHTS_ONLY_LOAD", "1")
    evil, marker = tmp_path / "model_0.pt", tmp_path / "ran"
    torch.save({"actor_state_dict": RunsCode(marker), "meta": {}}, evil)
    with pytest.raises(UserInputError, match="is not a readable checkpoint"):
        load_checkpoint(evil)
    assert not marker.exists()
