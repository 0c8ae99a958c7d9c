"""PPO's loop in process: what it saves and tells the writer, what it logs each iteration, the
observations its first step acts on, episode lengths spread only when asked, the stops on
non-finite env output, the time budget and a signal, the checkout's state, and restoring."""

from __future__ import annotations

import dataclasses
import signal
import types

import pytest
import rsl_rl.utils.logger
import torch

import locomotion
import locomotion.train.on_policy
from locomotion.checked_dataclasses import to_dict
from locomotion.config import load_task
from locomotion.env.env import LocomotionEnv
from locomotion.errors import UserInputError
from locomotion.train.checkpoint import checkpoint_meta, load_checkpoint
from locomotion.train.interrupt import Interrupt, Interrupted
from locomotion.train.logger import BudgetReached, read_metrics
from locomotion.train.on_policy import OnPolicyRunner
from locomotion.train.vecenv import RslRlVecEnv
from tests.train.conftest import record_inputs

NUM_ENVS, STEPS = 8, 4
SMALL = (
    f"algo.ppo.num_steps_per_env={STEPS}",
    "algo.ppo.save_interval=2",
    "algo.ppo.actor_hidden_dims=[16]",
    "algo.ppo.critic_hidden_dims=[16]",
    "algo.ppo.num_learning_epochs=1",
    "algo.ppo.num_mini_batches=1",
)


@pytest.fixture(scope="module")
def ppo_env():
    return LocomotionEnv(load_task("go1-flat", SMALL), NUM_ENVS, device="cpu")


def ppo_runner(env, run_dir, **options) -> OnPolicyRunner:
    return OnPolicyRunner(RslRlVecEnv(env), run_dir, "cpu", **({"deadline": None} | options))


def test_the_adapter_has_what_rsl_rl_s_vecenv_declares(ppo_env):
    """Code written against rsl_rl's VecEnv (a user's own runner, a log writer's store_config) reads these."""
    vecenv = RslRlVecEnv(ppo_env)
    shape = (vecenv.num_envs, vecenv.num_actions, vecenv.max_episode_length, vecenv.device)
    assert shape == (NUM_ENVS, 12, ppo_env.max_episode_steps, "cpu")
    assert vecenv.cfg == to_dict(ppo_env.cfg) and vecenv.cfg["name"] == "go1-flat"


@pytest.mark.parametrize(
    ("graph", "update_graph", "gpus", "replayed"),
    [(True, True, 1, True), (True, False, 1, False), (False, True, 1, False), (True, True, 2, False)],
)
def test_the_update_replays_from_a_graph_with_the_rollout_unless_the_task_or_gpus_say_not(
    graph, update_graph, gpus, replayed, ppo_env, tmp_path, monkeypatch
):
    made = {}

    def captured_step(fn, device, generators=(), enabled=True, remedy=""):
        made[fn.__name__] = types.SimpleNamespace(fn=fn, enabled=enabled, remedy=remedy)
        return made[fn.__name__]

    def as_rank_0_of(self) -> None:  # what the algorithm is told of the ranks, without a process group
        self.gpu_world_size, self.gpu_global_rank, self.is_distributed = gpus, 0, False
        self.cfg["multi_gpu"] = {"global_rank": 0, "world_size": gpus} if gpus > 1 else None

    monkeypatch.setattr(locomotion.train.on_policy, "CapturedStep", captured_step)
    monkeypatch.setattr(OnPolicyRunner, "_configure_multi_gpu", as_rank_0_of)
    settings = dataclasses.replace(ppo_env.cfg.algo.ppo, update_graph=update_graph)
    monkeypatch.setattr(
        ppo_env,
        "cfg",
        dataclasses.replace(ppo_env.cfg, algo=dataclasses.replace(ppo_env.cfg.algo, ppo=settings)),
    )
    runner = ppo_runner(ppo_env, tmp_path, graph=graph)
    assert runner.policy_step is made["_policy_step"] and made["_policy_step"].enabled is graph
    update_step = made["_mini_batch_step"]
    assert runner.alg.mini_batch_step is update_step and update_step.enabled is replayed
    assert (
        update_step.remedy == "start the run with --set algo.ppo.update_graph=false, or run it with --eager"
    )


def test_the_loop_saves_every_interval_and_the_last_and_logs_each_iteration(
    ppo_env, tmp_path, recording_writer, monkeypatch, capsys
):
    runner = ppo_runner(ppo_env, tmp_path)
    assert capsys.readouterr().out == ""  # not rsl_rl's print of both networks
    # the env moves on after the runner was made, as a resume's reset does
    ppo_env.step(torch.zeros(NUM_ENVS, ppo_env.num_actions))
    ppo_env.episode_length.zero_()
    at_start = ppo_env.obs.clone()
    acted_on = record_inputs(monkeypatch, runner.alg, "act")
    runner.purge_logs_from(2)
    runner.learn(4)
    printed = capsys.readouterr().out.splitlines()  # the first and the last iteration's progress lines
    assert [line.split(" |")[0] for line in printed] == ["[go1-flat] it 1/4", "[go1-flat] it 4/4"]
    torch.testing.assert_close(acted_on[0].to_dict(), at_start.to_dict())
    assert len(acted_on) == 4 * STEPS
    assert sorted(p.name for p in tmp_path.glob("model_*.pt")) == ["model_0.pt", "model_2.pt", "model_3.pt"]
    assert recording_writer.saved == [(str(tmp_path / f"model_{i}.pt"), i) for i in (0, 2, 3)]
    assert recording_writer.made == [2] and recording_writer.stops == 1
    assert not (tmp_path / "git").exists()  # rsl_rl's diff of the checkout only when asked for
    checkpoint = load_checkpoint(tmp_path / "model_3.pt")
    assert checkpoint["iter"] == 3 == runner.current_learning_iteration
    assert checkpoint["meta"].algo == "ppo"
    assert set(checkpoint["curricula"]) == set(ppo_env.curriculum_state())
    # not spread out at random (not asked for): none is longer than the steps run
    assert (ppo_env.episode_length <= 4 * STEPS).all()
    torch.testing.assert_close(runner.obs.to_dict(), ppo_env.obs.to_dict())  # the policy read the last obs
    metrics = {tag: [value for _, _, value in rows] for tag, rows in read_metrics(tmp_path).items()}
    assert [it for it, _, _ in read_metrics(tmp_path)["Perf/steps_per_s"]] == [0, 1, 2, 3]
    for i in range(4):
        collection, learning = metrics["Perf/collection_time"][i], metrics["Perf/learning_time"][i]
        assert 0 < collection < 60 and 0 < learning < 60
        assert metrics["Perf/steps_per_s"][i] * (collection + learning) == pytest.approx(
            STEPS * NUM_ENVS, rel=1e-4
        )
        assert metrics["Perf/collection_steps_per_s"][i] * collection == pytest.approx(
            STEPS * NUM_ENVS, rel=1e-4
        )


def test_asked_for_it_the_loop_spreads_the_episode_lengths_over_the_time_limit(ppo_env, tmp_path):
    runner = ppo_runner(ppo_env, tmp_path)
    ppo_env.episode_length.zero_()
    runner.learn(1, init_at_random_ep_len=True)
    lengths = ppo_env.episode_length
    assert len(set(lengths.tolist())) > NUM_ENVS // 2 and lengths.max() > STEPS


def test_non_finite_rewards_stop_the_run_before_it_logs_or_saves(ppo_env, tmp_path, monkeypatch):
    env = RslRlVecEnv(ppo_env)
    runner = OnPolicyRunner(env, tmp_path, "cpu", deadline=None)
    step = env.step
    first = [True]

    def nan_rewards(actions):  # at the first step only: the check covers every step of the rollout
        obs, rewards, dones, extras = step(actions)
        nan, first[0] = first[0], False
        return obs, torch.full_like(rewards, float("nan")) if nan else rewards, dones, extras

    monkeypatch.setattr(env, "step", nan_rewards)
    with pytest.raises(RuntimeError, match="non-finite observations or rewards at iteration 0"):
        runner.learn(2)
    runner.logger.stop_logging_writer()  # `train` closes it after a raise
    assert not list(tmp_path.glob("model_*.pt")) and read_metrics(tmp_path) == {}


def test_at_the_deadline_the_loop_raises_after_that_iteration(ppo_env, tmp_path):
    runner = ppo_runner(ppo_env, tmp_path, deadline=0.0)  # long past
    runner.current_learning_iteration = 1  # as after a resume: iteration 1 is no save interval's
    with pytest.raises(BudgetReached) as raised:
        runner.learn(5)
    runner.logger.stop_logging_writer()
    assert raised.value.iteration == 1  # the runner (`train`) checkpoints it
    assert runner.current_learning_iteration == 1


def test_a_requested_stop_raises_after_that_iteration(ppo_env, tmp_path):
    stop = Interrupt()
    stop.signum = signal.SIGTERM  # as the handler records a signal
    runner = ppo_runner(ppo_env, tmp_path, interrupt=stop)
    runner.current_learning_iteration = 1
    with pytest.raises(Interrupted) as raised:
        runner.learn(5)
    runner.logger.stop_logging_writer()
    assert (raised.value.iteration, raised.value.signum) == (1, signal.SIGTERM)  # `train` checkpoints it


def test_the_checkout_s_state_is_stored_only_when_asked_for(ppo_env, tmp_path, monkeypatch):
    monkeypatch.setattr(rsl_rl.utils.logger.Logger, "_store_code_state", lambda self: ["git/diff"])
    asked = ppo_runner(ppo_env, tmp_path, log_git_diff=True)
    assert asked.logger._store_code_state() == ["git/diff"]
    assert locomotion.__file__ in asked.logger.git_status_repos  # our checkout's diff, besides rsl_rl's
    default = ppo_runner(ppo_env, tmp_path)
    assert default.logger._store_code_state() == []


def test_restoring_a_checkpoint_goes_on_after_its_iteration_with_its_weights(ppo_env, tmp_path):
    trained = ppo_runner(ppo_env, tmp_path)
    trained.learn(2)
    path = tmp_path / "model_1.pt"
    checkpoint = load_checkpoint(path)
    fresh = ppo_runner(ppo_env, tmp_path / "fresh")
    fresh.restore(checkpoint, path)
    assert fresh.current_learning_iteration == 2
    for key, value in trained.alg.actor.state_dict().items():
        torch.testing.assert_close(fresh.alg.actor.state_dict()[key], value, rtol=0, atol=0, msg=key)
    ours, theirs = (runner.alg.optimizer.state_dict() for runner in (fresh, trained))
    assert ours["param_groups"][0]["lr"] == theirs["param_groups"][0]["lr"]  # the adaptive rate, too
    assert [s["step"] for s in ours["state"].values()] == [s["step"] for s in theirs["state"].values()]
    # strictly: a weight missing is the checkpoint not fitting, not a network left half at random
    del checkpoint["actor_state_dict"][next(iter(checkpoint["actor_state_dict"]))]
    with pytest.raises(UserInputError, match=r"model_1\.pt does not fit this task: Error\(s\) in loading"):
        fresh.restore(checkpoint, path)
    with pytest.raises(UserInputError, match=r"model_1\.pt holds a 'td3' policy, not PPO"):
        fresh.restore({**load_checkpoint(path), "meta": checkpoint_meta(ppo_env, "td3")}, path)
