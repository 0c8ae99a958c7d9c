"""A checkpoint's meta (`CheckpointMeta`): written as plain data, read back checked, and format 1
(before the spec was kept) upgraded on read; the partial saves a kill leaves are cleared."""

from __future__ import annotations

import pytest
import torch

from locomotion.deploy import read_spec
from locomotion.errors import UserInputError
from locomotion.export import export
from locomotion.policy import bundled_policy
from locomotion.train.checkpoint import (
    CHECKPOINT_FORMAT,
    CheckpointMeta,
    load_checkpoint,
    remove_partial_saves,
    restore_state,
    save_atomic,
)
from tests.train.conftest import unlink_failing


def raw_checkpoint(path) -> dict:
    return torch.load(path, weights_only=True)


def test_the_meta_reads_back_as_written_and_holds_the_exported_spec(trained_run, tmp_path):
    raw = raw_checkpoint(trained_run / "model_1.pt")
    assert raw["meta"]["format"] == CHECKPOINT_FORMAT == 2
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
        (lambda meta: meta | {"format": 3}, "is a checkpoint of format 3; this locomotion reads 2 and 1"),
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
        (
            lambda meta: meta | {"spec": meta["spec"] | {"algo": 7}},
            "holds no readable locomotion meta: .*algo: expected a string, got 7",
        ),
    ],
)
def test_a_meta_of_another_format_or_broken_is_one_clear_error(trained_run, tmp_path, change, message):
    checkpoint = raw_checkpoint(trained_run / "model_1.pt")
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
    assert CheckpointMeta.from_dict(meta.to_dict(), "upgraded") == meta  # and saves as format 2


def test_a_format_1_checkpoint_with_broken_json_is_one_clear_error(tmp_path):
    checkpoint = raw_checkpoint(bundled_policy("go1-flat"))
    path = tmp_path / "model_0.pt"
    save_atomic(checkpoint | {"meta": checkpoint["meta"] | {"obs_layout": "{"}}, path)
    with pytest.raises(UserInputError, match=f"{path} holds no readable locomotion meta: Expecting"):
        load_checkpoint(path)


def test_a_format_1_checkpoint_whose_robot_changed_is_refused(tmp_path):
    checkpoint = raw_checkpoint(bundled_policy("go1-flat"))
    meta = checkpoint["meta"] | {"default_joint_pos": [0.5, *checkpoint["meta"]["default_joint_pos"][1:]]}
    path = tmp_path / "model_0.pt"
    save_atomic(checkpoint | {"meta": meta}, path)
    with pytest.raises(UserInputError, match="The checkpoint's robot 'go1' has changed since training"):
        load_checkpoint(path)


def test_a_policy_of_an_unknown_algorithm_is_named_with_the_valid_ones(trained_run, tmp_path):
    checkpoint = raw_checkpoint(trained_run / "model_1.pt")
    meta = checkpoint["meta"] | {"spec": checkpoint["meta"]["spec"] | {"algo": "dqn"}}
    path = tmp_path / "model_1.pt"
    save_atomic(checkpoint | {"meta": meta}, path)
    with pytest.raises(
        UserInputError,
        match=r"Unknown policy type 'dqn' in checkpoint .*model_1.pt. Valid types are: \['ppo'",
    ):
        load_checkpoint(path)


def test_restoring_goes_on_at_the_next_iteration_or_names_why_the_state_does_not_fit(trained_run):
    path = trained_run / "model_1.pt"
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
