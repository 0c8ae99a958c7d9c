"""What the training-loop tests share."""

from __future__ import annotations

import dataclasses
import os
import types
from pathlib import Path

import pytest

from locomotion.config import TaskConfig, load_task
from locomotion.train.logger import RunWriter
from locomotion.train.request import TrainRequest
from tests.conftest import FAST_PPO_SETTINGS

# Small networks and batches of SAC, TD3 or DDPG for the CPU; 4 env steps and 4 updates an iteration.
SMALL_OFF_POLICY = (
    "batch_size=64",
    "learning_starts=3",
    "updates_per_step=1",
    "n_step=2",
    "buffer_steps=64",
    "actor_hidden_dims=[32, 32]",
    "critic_hidden_dims=[32, 32]",
)


def small(algo: str) -> tuple[str, ...]:
    """SMALL_OFF_POLICY's settings of `algo`."""
    return tuple(f"algo.{algo}.{item}" for item in SMALL_OFF_POLICY)


@pytest.fixture(scope="session")
def fast_task() -> TaskConfig:
    """go1-flat with FAST_PPO's small networks and rollouts."""
    return load_task("go1-flat", FAST_PPO_SETTINGS)


def train_request(task: TaskConfig, run_dir: Path, **changes) -> TrainRequest:
    """A request as `locomotion train` makes one, for the tests: 8 worlds on the CPU, seed 0 and 2
    iterations, unless `changes` say otherwise."""
    request = TrainRequest(task, run_dir, num_envs=8, device="cpu", seed=0, iterations=2, minutes=None)
    return dataclasses.replace(request, **changes)


@pytest.fixture
def recording_writer(monkeypatch):
    """Every RunWriter's purge step, the checkpoints it was told of (W&B uploads them) and its stops."""
    record = types.SimpleNamespace(made=[], saved=[], stops=0)
    make, save_model, stop = RunWriter.__init__, RunWriter.save_model, RunWriter.stop

    def made(self, log_dir, purge_step=None):
        record.made.append(purge_step)
        make(self, log_dir, purge_step)

    def saved(self, model_path, it):
        record.saved.append((model_path, it))
        save_model(self, model_path, it)

    def stopped(self):
        record.stops += 1
        stop(self)

    monkeypatch.setattr(RunWriter, "__init__", made)
    monkeypatch.setattr(RunWriter, "save_model", saved)
    monkeypatch.setattr(RunWriter, "stop", stopped)
    return record


def record_inputs(monkeypatch, owner, name: str) -> list:
    """Copies of the observations `owner.<name>(obs)` is called with; the method still runs."""
    inputs = []
    method = getattr(owner, name)

    def recording(obs):
        inputs.append(obs.clone())
        return method(obs)

    monkeypatch.setattr(owner, name, recording)
    return inputs


def unlink_failing(monkeypatch, errors: dict[str, OSError]) -> None:
    """`os.unlink` raises `errors[name]` for a file of that name (one that cannot be removed, or is
    gone before its turn) and removes the others."""
    real_unlink = os.unlink

    def unlink(target, *args, **kwargs):
        name = os.path.basename(os.fspath(target))
        if name in errors:
            raise errors[name]
        real_unlink(target, *args, **kwargs)

    monkeypatch.setattr(os, "unlink", unlink)
