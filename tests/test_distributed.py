"""Two CPU processes over gloo, as torchrun starts them: networks stay identical across ranks, and
the collectives of locomotion.distributed give values worked by hand (in one process too)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import torch

from locomotion import distributed
from locomotion.train.logger import read_metrics
from tests.conftest import run_cli

WORKER = Path(__file__).with_name("distributed_worker.py")
COLLECTIVES = Path(__file__).with_name("distributed_collectives.py")


def torchrun(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    # --standalone: a rendezvous on a free local port, not the fixed 29500 that another job may hold
    command = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc-per-node=2",
        *map(str, args),
    ]
    return subprocess.run(command, capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("algo", ["ppo", "td3"])
def test_parameters_stay_identical_across_ranks(algo, tmp_path):
    result = torchrun(WORKER, tmp_path, algo)
    assert result.returncode == 0, result.stderr[-3000:]
    rank0, rank1 = (torch.load(tmp_path / f"rank_{r}.pt", weights_only=True) for r in (0, 1))
    assert rank0.keys() == rank1.keys()
    for name in rank0:
        torch.testing.assert_close(rank0[name], rank1[name], rtol=0, atol=0, msg=name)
    # The normalizers pooled both ranks' samples: 2 iterations × steps × 4 envs × 2 ranks.
    steps = {"ppo": 8, "td3": 4}[algo]
    count = rank0["obs_normalizer.count" if algo == "ppo" else "normalizer.count"]
    assert int(count) == 2 * steps * 4 * 2
    logged = read_metrics(tmp_path / "run")["Perf/nan_resets"]
    assert [iteration for iteration, _, _ in logged] == [0, 1]  # rank 0 alone logged, once an iteration


def test_torchrun_train_writes_one_run(tmp_path):
    run_dir = tmp_path / "run"
    result = torchrun(
        "-m",
        "locomotion",
        "train",
        "go1-flat",
        "--device",
        "cpu",
        "--num-envs",
        "4",
        "--iterations",
        "2",
        "--run-dir",
        run_dir,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert result.stdout.count("Last checkpoint:") == 1  # rank 0 alone reports and writes
    info = (run_dir / "run.json").read_text()
    assert '"world_size": 2' in info
    assert sorted(p.name for p in run_dir.glob("model_*.pt")) == ["model_0.pt", "model_1.pt"]


def test_gpus_needs_that_many_cuda_devices():
    result = run_cli("train", "go1-flat", "--gpus", "64")
    assert result.returncode == 2 and "--gpus 64 needs 64 CUDA devices" in result.stderr
    result = run_cli("train", "go1-flat", "--gpus", "2", "--device", "cpu")
    assert result.returncode == 2 and "--gpus trains on GPUs; drop --device cpu" in result.stderr


def test_the_collectives_average_broadcast_agree_and_pool_across_ranks():
    result = torchrun(COLLECTIVES, timeout=120)
    assert result.returncode == 0, result.stderr[-3000:]


def test_one_process_is_its_own_world(monkeypatch):
    for name in ("WORLD_SIZE", "RANK", "LOCAL_RANK"):
        monkeypatch.delenv(name, raising=False)
    assert distributed.ranks() == distributed.Ranks(1, 0, 0) and distributed.ranks().is_main
    assert distributed.rank_device("cuda") == "cuda"  # one process: the device as given
    distributed.init_process_group("cpu")  # no group to join
    assert not distributed.active() and not torch.distributed.is_initialized()
    value = torch.tensor(3.0)
    distributed.average(value)
    assert value.item() == 3.0
    layer = torch.nn.Linear(2, 1)
    layer.weight.grad = torch.ones(1, 2)
    distributed.average_gradients(layer.parameters())
    assert torch.equal(layer.weight.grad, torch.ones(1, 2))
    assert distributed.any_rank(True, "cpu") is True and distributed.any_rank(False, "cpu") is False
    count, mean, var = distributed.global_moments(torch.tensor([[1.0], [2.0], [3.0]]))
    assert (count.item(), mean.item(), var.item()) == (3, 2.0, pytest.approx(2 / 3))
