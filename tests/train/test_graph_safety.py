"""The training loops' collection steps, replayed as a CUDA graph replays them (emulated on the CPU,
see tests/graph_replay.py), collect exactly what eager collection collects, through updates of the
networks and their observation normalizers between rollouts, and the off-policy updates replayed so
learn exactly what eager ones learn; on a GPU, PPO's loop trains through its own recorded steps."""

from __future__ import annotations

import dataclasses
import importlib

import pytest
import torch

import locomotion.train.off_policy
import locomotion.train.on_policy
from locomotion.algos.common import OffPolicyAlgorithm
from locomotion.config import load_task
from locomotion.env.env import LocomotionEnv
from locomotion.train.checkpoint import checkpoint_meta
from locomotion.train.off_policy import OffPolicyRunner
from locomotion.train.on_policy import OnPolicyRunner
from locomotion.train.vecenv import RslRlVecEnv
from tests.env.test_graph_safety import busy
from tests.graph_replay import EmulatedStep
from tests.train.conftest import small

NUM_ENVS = 6
ROLLOUTS = 3


def ppo_rollouts(tmp_path, graph: bool) -> tuple[list[dict[str, torch.Tensor]], dict]:
    """Three rollouts of PPO with an update after each; what the storage held after each."""
    torch.manual_seed(0)  # the networks, and the actions they sample
    # the update stays eager: the CPU's Adam reads its step count on the host (on CUDA it does not,
    # and tests/algos/test_ppo.py replays the update from a CUDA graph)
    task = busy("go1-flat")
    task = dataclasses.replace(
        task, algo=dataclasses.replace(task.algo, ppo=dataclasses.replace(task.algo.ppo, update_graph=False))
    )
    env = LocomotionEnv(task, NUM_ENVS, device="cpu", seed=3)
    runner = OnPolicyRunner(RslRlVecEnv(env), tmp_path, "cpu", deadline=None, graph=graph)
    storage = runner.alg.storage
    held = []
    for _ in range(ROLLOUTS):
        with torch.inference_mode():
            for _ in range(runner.cfg["num_steps_per_env"]):
                runner.policy_step()
            runner.alg.compute_returns(runner.obs)
        fields = ("actions", "rewards", "dones", "values", "actions_log_prob", "returns")
        held.append(
            {name: getattr(storage, name).clone() for name in fields}
            | {f"obs/{group}": obs.clone() for group, obs in storage.observations.items()}
        )
        runner.alg.update()
    assert runner.policy_step.captured == graph
    return held, env.read_log() | runner.episodes.read()


def test_ppo_rollouts_replayed_from_a_graph_equal_eager_ones(tmp_path, monkeypatch):
    eager, eager_log = ppo_rollouts(tmp_path / "eager", graph=False)
    monkeypatch.setattr(locomotion.train.on_policy, "CapturedStep", EmulatedStep)
    replayed, replayed_log = ppo_rollouts(tmp_path / "replayed", graph=True)
    for k, (expected, got) in enumerate(zip(eager, replayed, strict=True)):
        for name, value in expected.items():
            torch.testing.assert_close(got[name], value, rtol=0, atol=0, msg=f"{name} of rollout {k}")
    assert replayed_log == eager_log


@pytest.fixture
def capturable_adam_on_the_cpu(monkeypatch):
    """The off-policy algorithms' Adam and AdamW as on CUDA: capturable, their step counts tensors
    that no host reads (the CPU's own Adam reads its step on the host, which no graph may hold)."""
    adam = importlib.import_module("torch.optim.adam")  # torch.optim does not expose it as an attribute
    monkeypatch.setattr(adam, "_get_capturable_supported_devices", lambda *_: ["cpu"])
    make = OffPolicyAlgorithm.make_optimizer

    def capturable(self, *args):
        optimizer = make(self, *args)
        for group in optimizer.param_groups:
            group["capturable"] = True
        return optimizer

    monkeypatch.setattr(OffPolicyAlgorithm, "make_optimizer", capturable)


def off_policy_iterations(tmp_path, algo: str, settings: tuple[str, ...], graph: bool):
    """Four iterations of `algo` (collection, then 4 updates), their steps replayed as CUDA graphs
    would be when `graph` is on: their logged scalars, and the networks' weights after them."""
    torch.manual_seed(0)
    task = load_task("go1-flat", (*small(algo), f"algo.{algo}.update_graph=true", *settings))
    env = LocomotionEnv(task, NUM_ENVS, device="cpu", seed=3)
    runner = OffPolicyRunner(env, algo, tmp_path, None, checkpoint_meta(env, algo), graph=graph)
    logs = [runner._iteration(it, writer=None) for it in range(4)]
    assert runner.collect_step.captured == graph
    # TD3 alternates updates without and with the actor step; DDPG and SAC step it every update
    kinds = (False, True) if runner.algo.policy_delay == 2 else (True,)
    assert all(runner.update_steps[with_actor].captured == graph for with_actor in kinds)
    for log in logs:  # the timings differ from run to run
        for key in [k for k in log if k.startswith("Perf/") and k != "Perf/nan_resets"]:
            del log[key]
    weights = {name: p.detach().clone() for name, p in runner.algo.actor.named_parameters()}
    return logs, weights | {
        f"critic.{n}": p.detach().clone() for n, p in runner.algo.critic.named_parameters()
    }


@pytest.mark.parametrize(
    ("algo", "settings"),
    [("td3", ()), ("td3", ("algo.td3.distributional=true",)), ("ddpg", ()), ("sac", ())],
    ids=["td3", "td3-c51", "ddpg", "sac"],
)
def test_off_policy_collection_and_updates_replayed_from_graphs_equal_eager_ones(
    algo, settings, tmp_path, monkeypatch, capturable_adam_on_the_cpu
):
    """Replays from iteration 1 on, while the replay buffer fills: each replayed batch is drawn from
    every step written since, the actor steps every `policy_delay`-th update, the targets follow."""
    eager_logs, eager_weights = off_policy_iterations(tmp_path / "eager", algo, settings, graph=False)
    monkeypatch.setattr(locomotion.train.off_policy, "CapturedStep", EmulatedStep)
    replayed_logs, replayed_weights = off_policy_iterations(tmp_path / "replayed", algo, settings, graph=True)
    assert replayed_logs == eager_logs
    assert "Loss/critic" in eager_logs[-1] and "Loss/actor" in eager_logs[-1]
    torch.testing.assert_close(replayed_weights, eager_weights, rtol=0, atol=0)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA graphs need a GPU")
def test_on_a_gpu_the_loop_collects_and_learns_through_its_own_replayed_steps(tmp_path):
    """The runner's own CapturedSteps, not stand-ins: recorded in the first iterations, each replay
    then steps the envs and writes the next row of the runner's storage without a host sync, and the
    replayed update trains the runner's networks on that rollout."""
    torch.manual_seed(0)
    env = LocomotionEnv(busy("go1-flat"), NUM_ENVS, device="cuda", seed=3)
    runner = OnPolicyRunner(RslRlVecEnv(env), tmp_path, "cuda", deadline=None)
    runner.learn(3)  # the first rollout records the policy step, the first update the mini-batch step
    assert runner.policy_step.captured and runner.alg.mini_batch_step.captured
    storage, steps = runner.alg.storage, runner.cfg["num_steps_per_env"]
    actions = storage.actions.clone()
    networks = [*runner.alg.actor.parameters(), *runner.alg.critic.parameters()]
    weights = [p.detach().clone() for p in networks]
    with torch.inference_mode():
        torch.cuda.set_sync_debug_mode("error")
        try:
            for _ in range(steps):
                runner.policy_step()
        finally:
            torch.cuda.set_sync_debug_mode("default")
        runner.alg.compute_returns(runner.obs)
    assert int(storage.index) == steps  # one row per replay
    assert (storage.actions != actions).flatten(1).any(1).all()  # every row written anew
    for group, obs in storage.observations.items():  # the envs moved between the rows
        assert (obs[1:] != obs[:-1]).flatten(1).any(1).all(), group
    torch.testing.assert_close(runner.obs.to_dict(), env.obs.to_dict())  # the policy reads the envs' last
    assert torch.isfinite(storage.returns).all()
    runner.alg.update()
    assert torch.equal(runner.alg._rollout["actions"], storage.actions.flatten(0, 1))  # learned from it
    for weight, before in zip(networks, weights, strict=True):
        assert torch.isfinite(weight).all() and not torch.equal(weight, before)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA graphs need a GPU")
def test_on_a_gpu_td3s_loop_collects_and_learns_through_its_own_replayed_steps(tmp_path):
    """The off-policy runner's own CapturedSteps: collection and both kinds of update recorded in the
    first iterations, then an iteration's updates replayed without a host sync, learning from the
    steps collected through the collection's replays."""
    torch.manual_seed(0)
    task = load_task("go1-flat", (*small("td3"), "algo.td3.update_graph=true"))
    env = LocomotionEnv(task, NUM_ENVS, device="cuda", seed=3)
    runner = OffPolicyRunner(env, "td3", tmp_path, None, checkpoint_meta(env, "td3"))
    for it in range(3):
        runner._iteration(it, writer=None)
    assert runner.collect_step.captured and all(step.captured for step in runner.update_steps.values())
    weights = [
        p.detach().clone() for p in (*runner.algo.actor.parameters(), *runner.algo.critic.parameters())
    ]
    held = int(runner.buffer._held)
    with torch.no_grad():
        runner.collect_step()
    runner.buffer.steps += 1
    assert int(runner.buffer._held) == held + 1  # the replayed collection stored a step
    torch.cuda.set_sync_debug_mode("error")
    try:
        for _ in range(4):
            runner.update_steps[runner.algo.count_update()]()
    finally:
        torch.cuda.set_sync_debug_mode("default")
    for weight, before in zip(
        (*runner.algo.actor.parameters(), *runner.algo.critic.parameters()), weights, strict=True
    ):
        assert torch.isfinite(weight).all() and not torch.equal(weight, before)
