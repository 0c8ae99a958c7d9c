"""The off-policy loop end to end: 2-iteration CPU runs of SAC and TD3 whose checkpoints play, eval
and export accept; resume, the time budget, a diverged learner and bad values. And the runner in
process: what it saves, logs, counts and prints, a requested stop, the critic's group."""

from __future__ import annotations

import dataclasses
import json
import signal
import time
import types

import numpy as np
import onnx
import onnxruntime
import pytest
import torch
from tensordict import TensorDict

from locomotion.config import load_task
from locomotion.deploy import read_spec
from locomotion.distributed import Ranks
from locomotion.env.env import LocomotionEnv
from locomotion.errors import LearnerDiverged, UserInputError
from locomotion.policy import build_actor
from locomotion.rollout import Rollout
from locomotion.train import off_policy
from locomotion.train.checkpoint import checkpoint_meta, load_checkpoint
from locomotion.train.interrupt import Interrupt, Interrupted
from locomotion.train.logger import read_metrics
from locomotion.train.off_policy import Means, OffPolicyRunner
from locomotion.train.runner import train
from tests.conftest import actions_from_weights, as_cli_settings, assert_runner_matches_env, run_cli
from tests.train.conftest import record_inputs, small, train_request

UPDATES_PER_ITERATION = 4  # small(): 4 env steps, one update each


@pytest.fixture(scope="module", params=["sac", "td3"])
def offpolicy_run(request, tmp_path_factory):
    """A 2-iteration go1-flat run of each algorithm on the CPU, as a user starts one."""
    run_dir = tmp_path_factory.mktemp("runs") / request.param
    sets = as_cli_settings(small(request.param))
    result = run_cli(
        "train",
        "go1-flat",
        "--algo",
        request.param,
        "--device",
        "cpu",
        "--num-envs",
        "8",
        "--iterations",
        "2",
        "--run-dir",
        run_dir,
        *sets,
    )
    assert result.returncode == 0, result.stderr
    return request.param, run_dir


def test_train_writes_checkpoints_logs_and_its_algorithm(offpolicy_run):
    algo, run_dir = offpolicy_run
    names = {p.name for p in run_dir.iterdir()}
    assert {"config.json", "run.json", "metrics.csv", "model_0.pt", "model_1.pt"} <= names
    assert json.loads((run_dir / "run.json").read_text())["algo"] == algo
    tags = {line.split(",")[2] for line in (run_dir / "metrics.csv").read_text().splitlines()[1:]}
    expected = {"Loss/critic", "Loss/actor", "Perf/steps_per_s", "Perf/updates_per_s", "Perf/nan_resets"}
    assert expected | ({"Loss/temperature", "Policy/alpha"} if algo == "sac" else set()) <= tags
    checkpoint = load_checkpoint(run_dir / "model_1.pt")
    assert checkpoint["iter"] == 1 and checkpoint["meta"].algo == algo
    assert checkpoint["updates"] == 2 * UPDATES_PER_ITERATION
    parts = {"actor", "critic", "critic_target", "actor_optimizer", "critic_optimizer"}
    parts |= {"temperature", "temperature_optimizer"} if algo == "sac" else {"actor_target"}
    assert {f"{part}_state_dict" for part in parts} <= set(checkpoint)


def test_play_records_a_rollout(offpolicy_run, tmp_path):
    _, run_dir = offpolicy_run
    out = tmp_path / "gait.npz"
    result = run_cli(
        "play",
        "go1-flat",
        "--checkpoint",
        run_dir / "model_1.pt",
        "--device",
        "cpu",
        "--num-envs",
        "3",
        "--steps",
        "20",
        "--record",
        out,
    )
    assert result.returncode == 0, result.stderr
    assert "lin-vel error" in result.stdout
    rollout = Rollout.load(out)
    assert rollout.qpos.shape == (20, 3, 19) and rollout.task == "go1-flat"


def test_eval_writes_its_report(offpolicy_run, tmp_path):
    _, run_dir = offpolicy_run
    out = tmp_path / "eval.json"
    result = run_cli(
        "eval",
        "go1-flat",
        "--checkpoint",
        run_dir / "model_1.pt",
        "--device",
        "cpu",
        "--num-envs",
        "9",
        "--json",
        out,
    )
    assert result.returncode == 0, result.stderr
    report = json.loads(out.read_text())
    assert report["num_envs"] == 9
    # One robot per eval command (go1-flat has 9): each row fell or not, and "all" is their mean.
    rows = report["per_command"]
    assert [(r["vx"], r["vy"], r["wz"]) for r in rows] == [
        tuple(c) for c in load_task("go1-flat").eval.commands
    ]
    assert all(r["fall_rate"] in (0.0, 1.0) for r in rows)
    assert report["overall"]["fall_rate"] == pytest.approx(sum(r["fall_rate"] for r in rows) / 9)
    # A robot that stood stayed up the whole 10 s; one that fell, less.
    for r in rows:
        assert (r["mean_episode_length_s"] == pytest.approx(10.0)) == (r["fall_rate"] == 0.0), r


def test_export_matches_the_torch_policy(offpolicy_run, tmp_path):
    algo, run_dir = offpolicy_run
    result = run_cli("export", run_dir / "model_1.pt", "--out", tmp_path)
    assert result.returncode == 0, result.stderr
    metadata = {p.key: p.value for p in onnx.load(tmp_path / "policy.onnx").metadata_props}
    spec = read_spec(metadata["locomotion_policy"])
    assert spec.algo == algo and spec.actions.bound == 2.0 and spec.observations.normalizer == "in_graph"
    checkpoint = load_checkpoint(run_dir / "model_1.pt")
    sizes = checkpoint["meta"].obs_sizes
    obs = torch.randn(5, sizes["policy"]) * 3
    groups = TensorDict({"policy": obs, "critic": torch.zeros(5, sizes["critic"])}, batch_size=[5])
    expected = actions_from_weights(checkpoint, obs, num_actions=12)
    with torch.no_grad():  # and the loader that play and export share agrees
        np.testing.assert_allclose(build_actor(checkpoint, groups, 12)(groups).numpy(), expected, atol=1e-5)
    bound = getattr(load_task("go1-flat").algo, algo).action_bound
    assert np.abs(expected).max() <= bound
    session = onnxruntime.InferenceSession(str(tmp_path / "policy.onnx"))
    (actions,) = session.run(["actions"], {"obs": obs.numpy()})
    np.testing.assert_allclose(actions, expected, rtol=1e-4, atol=1e-5)
    program = torch.export.load(tmp_path / "policy.pt2").module()
    np.testing.assert_allclose(program(obs).detach().numpy(), expected, rtol=1e-5, atol=1e-6)
    assert_runner_matches_env(run_dir / "model_1.pt", tmp_path)


def _adam_steps(state: dict) -> float:
    return max(float(s["step"]) for s in state["state"].values())


@pytest.mark.parametrize("algo", ["sac", "td3"])
def test_resume_goes_on_from_the_checkpoint(algo, tmp_path):
    request = train_request(load_task("go1-flat", small(algo)), tmp_path, algo=algo)
    train(request)
    before = load_checkpoint(tmp_path / "model_1.pt")
    train(dataclasses.replace(request, iterations=1, resume=True))
    after = load_checkpoint(tmp_path / "model_2.pt")
    assert after["iter"] == 2  # the counter went on from the checkpoint
    # The optimizers and the update count went on from their saved state, after refilling the buffer.
    assert after["updates"] == before["updates"] + UPDATES_PER_ITERATION
    critic_steps = [_adam_steps(c["critic_optimizer_state_dict"]) for c in (before, after)]
    assert critic_steps[1] == critic_steps[0] + UPDATES_PER_ITERATION
    # So did the normalizers: 4 more steps of 8 envs.
    for part in ("actor", "critic"):
        counts = [c[f"{part}_state_dict"]["normalizer.count"] for c in (before, after)]
        assert counts[1] == counts[0] + 4 * 8, part
    assert not torch.equal(
        after["actor_state_dict"]["net.0.weight"], before["actor_state_dict"]["net.0.weight"]
    )


def test_a_minutes_budget_saves_the_iteration_it_stops_after(tmp_path):
    request = train_request(
        load_task("go1-flat", small("td3")), tmp_path, iterations=None, minutes=1e-4, algo="td3"
    )
    assert train(request).name == "model_0.pt"
    assert [p.name for p in tmp_path.glob("model_*.pt")] == ["model_0.pt"]


@pytest.fixture(scope="module")
def td3_env():
    return LocomotionEnv(load_task("go1-flat", small("td3")), 8, device="cpu")


def test_a_non_finite_loss_stops_the_run_before_it_saves(td3_env, tmp_path):
    runner = OffPolicyRunner(td3_env, "td3", tmp_path, None, checkpoint_meta(td3_env, "td3"))
    with torch.no_grad():
        for p in runner.algo.critic.parameters():
            p.fill_(float("nan"))
    with pytest.raises(LearnerDiverged, match="Loss/critic"):
        runner.learn(2)
    assert not list(tmp_path.glob("model_*.pt"))


def test_ddpg_trains_one_critic_and_its_checkpoint_plays(tmp_path):
    request = train_request(load_task("go1-flat", small("ddpg")), tmp_path, iterations=1, algo="ddpg")
    checkpoint = load_checkpoint(train(request))
    assert checkpoint["meta"].algo == "ddpg" and checkpoint["updates"] == UPDATES_PER_ITERATION
    assert not any(key.startswith("q.1.") for key in checkpoint["critic_state_dict"])  # one critic
    env = LocomotionEnv(load_task("go1-flat"), 2, device="cpu")
    actions = build_actor(checkpoint, env.obs, env.num_actions)(env.obs)
    assert actions.shape == (2, 12) and actions.abs().max() <= 2.0


def test_a_distributional_td3_trains_resumes_and_its_checkpoint_plays(tmp_path):
    settings = (*small("td3"), "algo.td3.distributional=true", "algo.td3.num_atoms=11")
    request = train_request(load_task("go1-flat", settings), tmp_path, iterations=1, algo="td3")
    checkpoint = load_checkpoint(train(request))
    biases = [
        v for k, v in checkpoint["critic_state_dict"].items() if k.startswith("q.0.") and k.endswith("bias")
    ]
    assert biases[-1].shape == (11,)  # a distribution over 11 atoms, not one value
    resumed = train(dataclasses.replace(request, iterations=1, resume=True))  # one more
    assert load_checkpoint(resumed)["updates"] == 2 * UPDATES_PER_ITERATION
    env = LocomotionEnv(load_task("go1-flat"), 2, device="cpu")
    assert build_actor(load_checkpoint(resumed), env.obs, env.num_actions)(env.obs).shape == (2, 12)


def test_an_unknown_algorithm_is_named(td3_env, tmp_path):
    with pytest.raises(UserInputError, match=r"Unknown algorithm 'dqn'. Valid algorithms are: \['ddpg'"):
        OffPolicyRunner(td3_env, "dqn", tmp_path, None, {})


def test_a_checkpoint_of_another_algorithm_does_not_resume(td3_env, tmp_path):
    runner = OffPolicyRunner(td3_env, "td3", tmp_path, None, checkpoint_meta(td3_env, "td3"))
    with pytest.raises(UserInputError, match=r"model_0\.pt holds a 'sac' policy, not TD3"):
        runner.restore({"meta": checkpoint_meta(td3_env, "sac"), "iter": 0}, tmp_path / "model_0.pt")


def test_bad_values_are_named_when_the_task_is_built():
    with pytest.raises(
        UserInputError,
        match=r"algo.td3.learning_starts must be in \(n_step = 3, buffer_steps = 4096\], got 3",
    ):
        load_task("go1-flat", ("algo.td3.n_step=3", "algo.td3.learning_starts=3"))
    with pytest.raises(
        UserInputError,
        match=r"algo.td3.exploration_std must be \[lo, hi\] with 0 <= lo <= hi, got \[0.5, 0.1\]",
    ):
        load_task("go1-flat", ("algo.td3.exploration_std=[0.5, 0.1]",))
    with pytest.raises(UserInputError, match=r"algo.sac.gamma must be in \(0, 1\], got 1.5"):
        load_task("go1-flat", ("algo.sac.gamma=1.5",))
    with pytest.raises(UserInputError, match=r"algo.td3.smoothing_clip must be >= 0, got -0.1"):
        load_task("go1-flat", ("algo.td3.smoothing_clip=-0.1",))
    with pytest.raises(
        UserInputError, match=r"algo.td3.value_range must be \[lo, hi\] with lo < hi, got \[1.0, -1.0\]"
    ):
        load_task("go1-flat", ("algo.td3.value_range=[1.0, -1.0]",))
    with pytest.raises(UserInputError, match=r"algo.td3.num_atoms must be >= 2, got 1"):
        load_task("go1-flat", ("algo.td3.num_atoms=1",))


def test_means_weigh_each_value_by_its_samples_and_drop_keys_without_any():
    means = Means("cpu")
    means.add({"Loss/critic": torch.tensor(2.0), "Perf/nan_resets": torch.tensor(3)})
    means.add({"Loss/critic": torch.tensor(4.0)})
    means.add({"Train/mean_reward": torch.tensor(5.0)}, count=torch.tensor(2))  # two episodes ended
    means.add({"Train/mean_reward": torch.tensor(2.0)}, count=torch.tensor(1))
    means.add({"Train/mean_episode_length": torch.tensor(0.0)}, count=torch.tensor(0))  # none ended
    assert means.result() == {"Loss/critic": 3.0, "Perf/nan_resets": 3.0, "Train/mean_reward": 4.0}


def td3_runner(env, run_dir, **changes) -> OffPolicyRunner:
    """A TD3 runner with loop settings changed (the networks and buffer are built before)."""
    runner = OffPolicyRunner(env, "td3", run_dir, None, checkpoint_meta(env, "td3"))
    runner.cfg = dataclasses.replace(runner.cfg, **changes)
    return runner


def test_the_loop_saves_every_interval_and_the_last_and_logs_each_iteration(
    td3_env, tmp_path, recording_writer, monkeypatch
):
    runner = td3_runner(td3_env, tmp_path, save_interval=2)
    # the env moves on after the runner was made, as a resume's reset does
    td3_env.step(torch.zeros(td3_env.num_envs, td3_env.num_actions))
    td3_env.episode_length.zero_()
    at_start = td3_env.obs.clone()
    observed = record_inputs(monkeypatch, runner.algo, "observe")
    runner.purge_logs_from(2)
    runner.learn(4)
    torch.testing.assert_close(observed[0].to_dict(), at_start.to_dict())  # the first step acts on them
    assert sorted(p.name for p in tmp_path.glob("model_*.pt")) == ["model_0.pt", "model_2.pt", "model_3.pt"]
    assert recording_writer.saved == [(str(tmp_path / f"model_{i}.pt"), i) for i in (0, 2, 3)]
    assert recording_writer.made == [2] and recording_writer.stops == 1 and runner.writer is None
    checkpoint = load_checkpoint(tmp_path / "model_3.pt")
    assert checkpoint["iter"] == 3 and set(checkpoint["curricula"]) == set(td3_env.curriculum_state())
    # 4 iterations of 4 steps: every step stored and counted, 4 updates each (learning_starts = 3)
    assert runner.buffer.steps == 16 and runner.algo.updates == 16
    # not spread out at random (not asked for): none is longer than the steps run
    assert (td3_env.episode_length <= 16).all()
    assert (runner.algo.noise_std > 0).all()  # every env drew its exploration at the first step
    torch.testing.assert_close(runner.obs.to_dict(), td3_env.obs.to_dict())  # the actor read the last obs
    metrics = {tag: [value for _, _, value in rows] for tag, rows in read_metrics(tmp_path).items()}
    assert [it for it, _, _ in read_metrics(tmp_path)["Loss/critic"]] == [0, 1, 2, 3]
    for i in range(4):
        seconds = metrics["Perf/collection_time"][i] + metrics["Perf/learning_time"][i]
        assert 0 < metrics["Perf/collection_time"][i] < 60 and 0 < metrics["Perf/learning_time"][i] < 60
        assert metrics["Perf/steps_per_s"][i] * seconds == pytest.approx(4 * td3_env.num_envs, rel=1e-4)
        assert metrics["Perf/updates_per_s"][i] * seconds == pytest.approx(UPDATES_PER_ITERATION, rel=1e-4)


def test_updates_start_once_the_buffer_holds_learning_starts_steps(td3_env, tmp_path):
    runner = td3_runner(td3_env, tmp_path, learning_starts=5)
    runner.learn(1)  # 4 steps stored: none yet
    assert runner.algo.updates == 0 and "Loss/critic" not in read_metrics(tmp_path)
    runner = td3_runner(td3_env, tmp_path / "at", learning_starts=4)
    runner.learn(1)  # 4 of 4: it learns
    assert runner.algo.updates == 4


@pytest.mark.parametrize(
    ("graph", "update_graph", "world_size", "replayed"),
    [(True, True, 1, True), (True, False, 1, False), (False, True, 1, False), (True, True, 2, False)],
)
def test_updates_replay_from_graphs_of_each_kind_unless_the_task_or_gpus_say_not(
    graph, update_graph, world_size, replayed, td3_env, tmp_path, monkeypatch
):
    """TD3's updates alternate between its two recorded kinds: the critic step alone, and with the
    actor step and targets every `policy_delay` = 2nd update."""
    made, called = {}, []

    class Step:
        def __init__(self, fn, device, generators=(), enabled=True, remedy=""):
            self.fn, self.enabled, self.remedy = fn, enabled, remedy
            made.setdefault("collect" if generators else "updates", []).append(self)

        def __call__(self):
            called.append(self)
            return self.fn()

    monkeypatch.setattr(off_policy, "CapturedStep", Step)
    monkeypatch.setattr(off_policy, "ranks", lambda: Ranks(world_size=world_size))
    monkeypatch.setattr(off_policy, "init_process_group", lambda device: None)
    settings = dataclasses.replace(td3_env.cfg.algo.td3, update_graph=update_graph)
    algo = dataclasses.replace(td3_env.cfg.algo, td3=settings)
    monkeypatch.setattr(td3_env, "cfg", dataclasses.replace(td3_env.cfg, algo=algo))
    runner = OffPolicyRunner(td3_env, "td3", tmp_path, None, checkpoint_meta(td3_env, "td3"), graph=graph)
    (collect,) = made["collect"]
    assert runner.collect_step is collect and collect.enabled is graph
    assert [runner.update_steps[False], runner.update_steps[True]] == made["updates"]
    for step in made["updates"]:
        assert step.enabled is replayed
        assert step.remedy == "start the run with --set algo.td3.update_graph=false, or run it with --eager"
    runner._iteration(0, writer=None)
    updates = [step for step in called if step is not collect]
    assert updates == [runner.update_steps[False], runner.update_steps[True]] * 2
    assert runner.algo.updates == UPDATES_PER_ITERATION


def test_episodes_that_end_are_logged(td3_env, tmp_path):
    td3_env.episode_length.fill_(td3_env.max_episode_steps - 2)  # every episode ends by step 2
    runner = td3_runner(td3_env, tmp_path)
    runner.learn(1)
    metrics = read_metrics(tmp_path)
    (length,) = [value for _, _, value in metrics["Train/mean_episode_length"]]
    assert 0 < length <= 2  # 2 at the time limit, less for a robot that fell before it
    assert "Train/mean_reward" in metrics


def test_a_requested_stop_checkpoints_that_iteration_and_raises(td3_env, tmp_path):
    stop = Interrupt()
    stop.signum = signal.SIGTERM  # as the handler records a signal
    runner = OffPolicyRunner(td3_env, "td3", tmp_path, None, checkpoint_meta(td3_env, "td3"), interrupt=stop)
    runner.current_learning_iteration = 1  # as after a resume: iteration 1 is no save interval's
    with pytest.raises(Interrupted) as raised:
        runner.learn(5)
    assert (raised.value.iteration, raised.value.signum) == (1, signal.SIGTERM)
    assert [p.name for p in tmp_path.glob("model_*.pt")] == ["model_1.pt"]


def test_at_the_deadline_it_saves_that_iteration_and_stops(td3_env, tmp_path):
    runner = OffPolicyRunner(td3_env, "td3", tmp_path, time.monotonic(), checkpoint_meta(td3_env, "td3"))
    runner.current_learning_iteration = 1
    runner.learn(5)
    assert [p.name for p in tmp_path.glob("model_*.pt")] == ["model_1.pt"]


def test_the_critics_read_the_critic_group_or_else_the_policy_group(td3_env, tmp_path):
    runner = OffPolicyRunner(td3_env, "td3", tmp_path, None, {})
    assert runner.algo.critic_group == "critic"
    assert runner.algo.critic.normalizer.mean.shape == td3_env.obs["critic"].shape[1:]
    task = td3_env.cfg
    policy_only = dataclasses.replace(task, observations={"policy": task.observations["policy"]})
    env = LocomotionEnv(policy_only, 2, device="cpu")
    runner = OffPolicyRunner(env, "td3", tmp_path, None, {})
    assert runner.algo.critic_group == "policy"
    assert runner.algo.critic.normalizer.mean.shape == env.obs["policy"].shape[1:]


def test_progress_prints_a_line_every_10_s_and_after_the_first_and_last_iterations(
    td3_env, tmp_path, monkeypatch
):
    clock = [100.0]
    monkeypatch.setattr(off_policy, "time", types.SimpleNamespace(monotonic=lambda: clock[0]))
    printed: list[tuple[str, dict]] = []
    monkeypatch.setattr("builtins.print", lambda line, **kwargs: printed.append((line, kwargs)))
    runner = OffPolicyRunner(td3_env, "td3", tmp_path, None, {})
    scalars = {"Perf/steps_per_s": 123456.0, "Perf/updates_per_s": 678.0, "Train/mean_reward": 1.5}
    for now, it in ((100.0, 0), (109.9, 1), (110.0, 2), (115.0, 3)):
        clock[0] = now
        runner._progress(it, 0, 4, scalars)
    clock[0] = 116.0
    runner._progress(4, 0, 4, {"Perf/steps_per_s": 2000.0, "Perf/updates_per_s": 5.0})
    runner.deadline = 1.0  # a time budget: the iteration alone, the last is not known
    clock[0] = 200.0
    runner._progress(7, 0, 9, scalars)
    lines = [line for line, _ in printed]
    assert lines == [
        "[go1-flat td3] it 1/5    123.5k steps/s     678 updates/s  reward     1.50",
        "[go1-flat td3] it 3/5    123.5k steps/s     678 updates/s  reward     1.50",
        "[go1-flat td3] it 5/5      2.0k steps/s       5 updates/s  reward        -",
        "[go1-flat td3] it 7    123.5k steps/s     678 updates/s  reward     1.50",
    ]
    assert all(kwargs == {"flush": True} for _, kwargs in printed)  # a piped log shows each line as it comes
