"""One of the two ranks that test_distributed.py starts with torchrun: each collective of
locomotion.distributed, checked on values worked by hand; an assertion that fails exits non-zero."""

from __future__ import annotations

import os

import torch
import torch.distributed as dist

from locomotion import distributed


def main() -> None:
    rank = int(os.environ["RANK"])
    assert distributed.ranks() == distributed.Ranks(world_size=2, rank=rank, local_rank=rank)
    assert distributed.rank_device("cuda") == f"cuda:{rank}" and distributed.rank_device("cpu") == "cpu"
    distributed.init_process_group("cpu")
    assert distributed.active() and dist.get_backend() == "gloo"
    distributed.init_process_group("cpu")  # a second runner in the process joins no second group

    value = torch.tensor(rank + 1.0)  # 1 and 2
    distributed.average(value)
    assert value.item() == 1.5

    layer = torch.nn.Linear(2, 1)
    layer.weight.grad = torch.full((1, 2), rank + 1.0)  # 1 and 2: the mean is 1.5
    distributed.average_gradients(layer.parameters())  # the bias has no gradient: skipped
    assert torch.equal(layer.weight.grad, torch.full((1, 2), 1.5)) and layer.bias.grad is None

    norm = torch.nn.BatchNorm1d(1)
    with torch.no_grad():
        norm.weight.fill_(10.0 + rank)
    norm.running_mean.fill_(5.0 + rank)
    distributed.broadcast_modules([norm])  # parameters and buffers alike become rank 0's
    assert (norm.weight.item(), norm.running_mean.item()) == (10.0, 5.0)

    assert distributed.any_rank(rank == 1, "cpu") is True and distributed.any_rank(False, "cpu") is False

    # Per column. The first: rank 0 holds 1, 2, 3 and rank 1 holds 10, 20: N = 5, μ = 36 / 5 = 7.2,
    # σ² = (1 + 4 + 9 + 100 + 400) / 5 − 7.2² = 102.8 − 51.84 = 50.96. The second: 0, 0, 0 and 5, 5:
    # μ = 10 / 5 = 2, σ² = (25 + 25) / 5 − 2² = 6.
    x = (
        torch.tensor([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
        if rank == 0
        else torch.tensor([[10.0, 5.0], [20.0, 5.0]])
    )
    count, mean, var = distributed.global_moments(x)
    assert count.item() == 5
    torch.testing.assert_close(mean, torch.tensor([7.2, 2.0]))
    torch.testing.assert_close(var, torch.tensor([50.96, 6.0]))
    dist.destroy_process_group()


if __name__ == "__main__":
    main()
