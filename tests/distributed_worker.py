"""One rank of the 2-process test in test_distributed.py, started by torchrun: trains 2 iterations
with the production runners, then writes this rank's networks to OUT/rank_<r>.pt."""

from __future__ import annotations

import sys
from pathlib import Path

import torch

from locomotion.config import load_task
from locomotion.distributed import ranks
from locomotion.env.env import LocomotionEnv
from locomotion.train.checkpoint import checkpoint_meta
from locomotion.train.off_policy import OffPolicyRunner
from locomotion.train.on_policy import OnPolicyRunner
from locomotion.train.vecenv import RslRlVecEnv

TINY = {
    "ppo": ("algo.ppo.num_steps_per_env=8",),
    "td3": (
        "algo.td3.batch_size=64",
        "algo.td3.steps_per_iteration=4",
        "algo.td3.learning_starts=4",
        "algo.td3.buffer_steps=64",
        "algo.td3.updates_per_step=1",
        "algo.td3.n_step=1",
    ),
}


def main(out: Path, algo: str) -> None:
    rank = ranks().rank
    torch.manual_seed(rank)  # different initial networks: the start must align them
    env = LocomotionEnv(load_task("go1-flat", TINY[algo]), num_envs=4, device="cpu", seed=rank)
    run_dir = out / "run"
    if algo == "ppo":
        runner = OnPolicyRunner(RslRlVecEnv(env), run_dir, "cpu", deadline=None)
        runner.learn(2)
        state = runner.alg.actor.state_dict()
    else:
        runner = OffPolicyRunner(env, algo, run_dir, None, checkpoint_meta(env, algo))
        runner.learn(2)
        state = runner.algo.actor.state_dict() | {
            f"critic.{k}": v for k, v in runner.algo.critic.state_dict().items()
        }
    torch.save(state, out / f"rank_{rank}.pt")


if __name__ == "__main__":
    main(Path(sys.argv[1]), sys.argv[2])
