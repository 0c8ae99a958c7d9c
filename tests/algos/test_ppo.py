"""PPO (`locomotion/algos/ppo.py`): the rsl_rl configuration a task's settings become, the rollout
buffer written at a device-held step, and the update that keeps its buffers where a graph reads them."""

from __future__ import annotations

import dataclasses
import math
import types

import pytest
import rsl_rl.algorithms
import rsl_rl.algorithms.ppo
import rsl_rl.modules
import torch
from rsl_rl.models import MLPModel
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

from locomotion.algos.ppo import (
    PPO,
    GaussianDistribution,
    RolloutBuffer,
    adapted_learning_rate,
    obs_groups,
    rsl_rl_cfg,
)
from locomotion.config import load_task
from locomotion.errors import UserInputError
from locomotion.sim.capture import CapturedStep

NUM_ENVS, NUM_STEPS, NUM_ACTIONS = 3, 4, 2
# every PPO setting away from its default (but obs_normalization, which the update test below
# needs; the mapping test turns it off), so that a setting carried to the wrong key shows
SETTINGS = {
    "num_steps_per_env": NUM_STEPS,
    "save_interval": 7,
    "actor_hidden_dims": [16, 8],
    "critic_hidden_dims": [12],
    "activation": "tanh",
    "init_noise_std": 0.3,
    "obs_normalization": True,
    "learning_rate": 2e-4,
    "num_learning_epochs": 2,
    "num_mini_batches": 3,
    "clip_param": 0.1,
    "gamma": 0.97,
    "lam": 0.9,
    "value_loss_coef": 0.5,
    "entropy_coef": 0.002,
    "desired_kl": 0.02,
    "max_grad_norm": 0.7,
    "schedule": "fixed",
    "compile": True,
}


PASSED_TO_PPO = (
    "num_learning_epochs",
    "num_mini_batches",
    "clip_param",
    "gamma",
    "lam",
    "value_loss_coef",
    "entropy_coef",
    "learning_rate",
    "max_grad_norm",
    "schedule",
    "desired_kl",
)


def task(**changes):
    settings = SETTINGS | changes
    return load_task("go1-flat", tuple(f"algo.ppo.{key}={value}".lower() for key, value in settings.items()))


def test_every_setting_reaches_its_rsl_rl_key():
    assert rsl_rl_cfg(task(obs_normalization=False)) == {
        "num_steps_per_env": NUM_STEPS,
        "torch_compile_mode": "default",
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
        # rsl_rl's PPO takes these under our settings' own names
        "algorithm": {"class_name": "locomotion.algos.ppo:PPO"}
        | {key: SETTINGS[key] for key in PASSED_TO_PPO},
        "actor": {
            "class_name": "MLPModel",
            "hidden_dims": [16, 8],
            "activation": "tanh",
            "obs_normalization": False,
            "distribution_cfg": {"class_name": "locomotion.algos.ppo:GaussianDistribution", "init_std": 0.3},
        },
        "critic": {
            "class_name": "MLPModel",
            "hidden_dims": [12],
            "activation": "tanh",
            "obs_normalization": False,
        },
    }
    assert rsl_rl_cfg(task(compile=False))["torch_compile_mode"] is None


def test_the_critic_reads_the_privileged_group_when_the_task_has_one():
    assert obs_groups(load_task("go1-flat")) == {"actor": ["policy"], "critic": ["critic"]}
    with_critic = load_task("go1-flat")
    without = dataclasses.replace(with_critic, observations={"policy": with_critic.observations["policy"]})
    assert obs_groups(without) == {"actor": ["policy"], "critic": ["policy"]}


def test_more_mini_batches_than_transitions_are_refused():
    settings = task(num_mini_batches=NUM_ENVS * NUM_STEPS).algo.ppo
    PPO.check(settings, NUM_ENVS)
    with pytest.raises(
        UserInputError, match=r"num_mini_batches must be <= num_envs × num_steps_per_env = 12, got 13"
    ):
        PPO.check(task(num_mini_batches=13).algo.ppo, NUM_ENVS)


def observations() -> TensorDict:
    return TensorDict(
        {"policy": torch.randn(NUM_ENVS, 5), "critic": torch.randn(NUM_ENVS, 7)}, batch_size=[NUM_ENVS]
    )


def transition() -> RolloutStorage.Transition:
    step = RolloutStorage.Transition()
    step.observations = observations()
    step.actions = torch.randn(NUM_ENVS, NUM_ACTIONS)
    step.rewards = torch.randn(NUM_ENVS)
    step.dones = torch.rand(NUM_ENVS) < 0.5
    step.values = torch.randn(NUM_ENVS, 1)
    step.actions_log_prob = torch.randn(NUM_ENVS)
    step.distribution_params = (torch.randn(NUM_ENVS, NUM_ACTIONS), torch.rand(NUM_ENVS, NUM_ACTIONS))
    return step


def test_the_rollout_buffer_stores_what_rsl_rls_storage_stores_and_starts_over_when_cleared():
    torch.manual_seed(0)
    plain = RolloutStorage("rl", NUM_ENVS, NUM_STEPS, observations(), [NUM_ACTIONS])
    buffer = RolloutBuffer(RolloutStorage("rl", NUM_ENVS, NUM_STEPS, observations(), [NUM_ACTIONS]))
    steps = [transition() for _ in range(NUM_STEPS + 1)]
    for step in steps[:NUM_STEPS]:
        plain.add_transition(step)
        buffer.add_transition(step)
    assert buffer.index.tolist() == [NUM_STEPS]
    for name in ("rewards", "actions", "dones", "values", "actions_log_prob"):
        torch.testing.assert_close(getattr(buffer, name), getattr(plain, name), rtol=0, atol=0, msg=name)
    for group in ("policy", "critic"):
        torch.testing.assert_close(buffer.observations[group], plain.observations[group], rtol=0, atol=0)
    for ours, theirs in zip(buffer.distribution_params, plain.distribution_params, strict=True):
        torch.testing.assert_close(ours, theirs, rtol=0, atol=0)

    buffer.clear()  # the next rollout writes from its first step again
    assert buffer.index.tolist() == [0]
    buffer.add_transition(steps[-1])
    torch.testing.assert_close(buffer.actions[0], steps[-1].actions, rtol=0, atol=0)
    torch.testing.assert_close(buffer.actions[1], plain.actions[1], rtol=0, atol=0)


def new_algorithm(device: str = "cpu", **changes) -> PPO:
    env = types.SimpleNamespace(num_envs=NUM_ENVS, num_actions=NUM_ACTIONS)
    cfg = rsl_rl_cfg(task(compile=False, num_mini_batches=2, **changes)) | {"multi_gpu": None}
    return PPO.construct_algorithm(observations().to(device), env, cfg, device)


def rollout(algorithm: PPO) -> None:
    """One rollout of random observations and rewards, some episodes ending, and its returns."""
    device = algorithm.device
    with torch.inference_mode():
        for _ in range(NUM_STEPS):
            obs = observations().to(device)
            algorithm.act(obs)
            dones = (torch.rand(NUM_ENVS) < 0.3).to(device)
            algorithm.process_env_step(obs, torch.randn(NUM_ENVS, device=device), dones, {})
        algorithm.compute_returns(observations().to(device))


def rollout_and_update(algorithm: PPO) -> None:
    """One rollout, then an update (normalizers and weights move)."""
    rollout(algorithm)
    algorithm.update()


def trained_algorithm() -> PPO:
    algorithm = new_algorithm()
    rollout_and_update(algorithm)
    return algorithm


def test_an_update_keeps_every_model_buffer_where_a_captured_step_reads_it():
    torch.manual_seed(0)
    algorithm = new_algorithm()
    assert isinstance(algorithm, PPO) and isinstance(algorithm.storage, RolloutBuffer)
    held = {
        (id(module), name): buffer
        for module in algorithm._buffer_owners()
        for name, buffer in module._buffers.items()
        if buffer is not None
    }
    before = {key: buffer.clone() for key, buffer in held.items()}
    rollout_and_update(algorithm)
    after = {
        (id(module), name): buffer
        for module in algorithm._buffer_owners()
        for name, buffer in module._buffers.items()
    }
    assert all(after[key] is buffer for key, buffer in held.items())  # the same tensors ...
    assert any(
        not torch.equal(buffer, before[key]) for key, buffer in held.items()
    )  # ... with the new values


def test_the_policy_samples_as_rsl_rls_gaussian_does_draw_for_draw():
    ours, theirs = (
        GaussianDistribution(NUM_ACTIONS, init_std=0.3),
        rsl_rl.modules.GaussianDistribution(NUM_ACTIONS),
    )
    theirs.load_state_dict(ours.state_dict())
    mean = torch.randn(5, NUM_ACTIONS)
    ours.update(mean)
    theirs.update(mean)
    for _ in range(3):
        seed = torch.seed()
        sample = ours.sample()
        torch.manual_seed(seed)
        torch.testing.assert_close(sample, theirs.sample(), rtol=0, atol=0)
    assert not torch.allclose(ours.sample(), ours.sample())  # it draws


def test_the_adaptive_learning_rate_follows_rsl_rls_rule_and_bounds():
    # desired KL 0.25, so that 2× and ½ of it are exact in float32
    cases = [  # (lr, KL, the lr after)
        (3e-4, 1.25, 2e-4),  # over 2×: ÷1.5
        (1.2e-5, 1.25, 1e-5),  # ... but not below 1e-5
        (3e-4, 0.7, 2e-4),  # 2.8×: still over
        (3e-4, 0.5, 3e-4),  # exactly 2×: kept
        (3e-4, 0.025, 4.5e-4),  # under ½: ×1.5
        (8e-3, 0.025, 1e-2),  # ... but not above 1e-2
        (3e-4, 0.1, 4.5e-4),  # 0.4×: still under
        (3e-4, 0.125, 3e-4),  # exactly ½: kept
        (3e-4, 0.0, 3e-4),  # 0 (the policy has not moved yet): kept
        (3e-4, 0.25, 3e-4),  # within: kept
    ]
    lr, kl, expected = (torch.tensor(column) for column in zip(*cases, strict=True))
    torch.testing.assert_close(adapted_learning_rate(lr, kl, 0.25), expected, rtol=1e-6, atol=0)


@pytest.mark.parametrize(
    ("schedule", "desired_kl", "lr_moves"),
    # the KL always too high, always too low, and either (so that its value matters)
    [("fixed", 0.02, 0), ("adaptive", 1e-9, -1), ("adaptive", 1e3, 1), ("adaptive", 1e-5, None)],
)
def test_updates_take_the_steps_rsl_rls_update_takes(schedule, desired_kl, lr_moves, monkeypatch):
    kl_inputs: list[tuple[torch.Tensor, ...]] = []  # (old mean, old std, new mean, new std) per step
    kl_divergence = MLPModel.get_kl_divergence

    def recorded_kl_divergence(model, old, new):
        kl_inputs.append(tuple(p.detach().clone() for p in (*old, *new)))
        return kl_divergence(model, old, new)

    monkeypatch.setattr(MLPModel, "get_kl_divergence", recorded_kl_divergence)
    algorithms = []
    for _ in range(2):  # the same networks, rollout and mini-batch order
        torch.manual_seed(0)
        # a clip range small enough that both clips bind after the first step
        algorithms.append(new_algorithm(schedule=schedule, desired_kl=desired_kl, clip_param=1e-4))
        rollout(algorithms[-1])
    ours, theirs = algorithms
    before = [p.detach().clone() for p in (*ours.actor.parameters(), *ours.critic.parameters())]
    for k in range(2):  # the second update reads the second rollout
        if k:
            for algorithm in algorithms:
                torch.manual_seed(2)
                rollout(algorithm)
        torch.manual_seed(1)
        our_losses = ours.update()
        our_kl_inputs = kl_inputs[:]
        kl_inputs.clear()
        torch.manual_seed(1)
        their_losses = rsl_rl.algorithms.PPO.update(theirs)
        for mine, reference in zip(our_kl_inputs, kl_inputs, strict=True):  # old against new, in order
            for a, b in zip(mine, reference, strict=True):
                torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-7)
        kl_inputs.clear()
        assert our_losses.keys() == their_losses.keys()
        for key, value in their_losses.items():  # the surrogate, a mean near 0, loses digits
            assert our_losses[key] == pytest.approx(value, rel=1e-4), key
        assert ours.learning_rate == pytest.approx(theirs.learning_rate, rel=1e-6)
    # 2 updates × 2 epochs × 2 mini-batches, each but an update's first moving the rate by 1.5× (in
    # the first, the policy is still the rollout's: the KL is 0)
    if lr_moves is not None:
        assert round(math.log(ours.learning_rate / 2e-4, 1.5)) == lr_moves * 6
    for name in ("actor", "critic"):
        mine, reference = getattr(ours, name).state_dict(), getattr(theirs, name).state_dict()
        for key, value in reference.items():  # weights, and the normalizers updated after the steps
            torch.testing.assert_close(mine[key], value, rtol=1e-5, atol=1e-7, msg=f"{name} {key}")
    after = (*ours.actor.parameters(), *ours.critic.parameters())
    assert all(not torch.equal(p, q) for p, q in zip(after, before, strict=True))  # all of them learned
    moments = ours.optimizer.state_dict()["state"], theirs.optimizer.state_dict()["state"]
    for index, state in moments[1].items():
        torch.testing.assert_close(moments[0][index]["exp_avg_sq"], state["exp_avg_sq"], rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize(
    "unsupported",
    [
        {"rnd_cfg": {"weight": 1.0}},
        {"symmetry_cfg": {"use_data_augmentation": True}},
        {"normalize_advantage_per_mini_batch": True},
        {"use_mixed_precision": True},
    ],
)
def test_what_the_update_does_not_reproduce_is_refused(unsupported, monkeypatch):
    # stand-ins: only whether rsl_rl made them matters
    monkeypatch.setattr(rsl_rl.algorithms.ppo, "RandomNetworkDistillation", lambda **_: object())
    monkeypatch.setattr(rsl_rl.algorithms.ppo, "Symmetry", lambda **_: object())
    algorithm = new_algorithm()
    with pytest.raises(
        UserInputError,
        match=r"^RND, symmetry, per-mini-batch advantages and mixed precision are not supported$",
    ):
        PPO(algorithm.actor, algorithm.critic, algorithm.storage, **unsupported)


def test_the_play_actor_acts_as_the_trained_actors_mean():
    torch.manual_seed(0)
    algorithm = trained_algorithm()
    settings = task(compile=False)
    actor = PPO.play_actor(
        settings, settings.algo.ppo, observations(), NUM_ACTIONS, algorithm.actor.state_dict()
    )
    obs = observations()
    with torch.no_grad():
        torch.testing.assert_close(
            actor.eval()(obs), algorithm.actor(obs), rtol=0, atol=0
        )  # deterministic: the mean
    with pytest.raises(RuntimeError, match="Missing key"):
        PPO.play_actor(settings, settings.algo.ppo, obs, NUM_ACTIONS, {})


def test_a_saved_algorithm_loads_into_a_fresh_one_whole():
    torch.manual_seed(0)
    saved = trained_algorithm().save()
    fresh = trained_algorithm()
    lr = saved["optimizer_state_dict"]["param_groups"][0]["lr"]
    assert type(lr) is float  # a number in the file, not the tensor the optimizer holds
    fresh._lr.fill_(0.5)
    assert fresh.load(saved, None, strict=True) is True  # rsl_rl's "resumed"
    assert fresh.learning_rate == pytest.approx(lr) and type(fresh.learning_rate) is float
    assert all(group["lr"] is fresh._lr for group in fresh.optimizer.param_groups)  # adapted in place
    assert fresh._lr.item() == pytest.approx(lr)
    for name in ("actor", "critic"):
        for key, value in getattr(fresh, name).state_dict().items():
            torch.testing.assert_close(value, saved[f"{name}_state_dict"][key], rtol=0, atol=0, msg=key)
    loaded, kept = fresh.optimizer.state_dict()["state"], saved["optimizer_state_dict"]["state"]
    assert loaded.keys() == kept.keys()
    for index in kept:  # Adam's moments, not a fresh optimizer's
        torch.testing.assert_close(loaded[index]["exp_avg"], kept[index]["exp_avg"], rtol=0, atol=0)
    assert all(group["fused"] is False for group in fresh.optimizer.param_groups)  # CPU: no fused Adam
    with pytest.raises(RuntimeError, match="Missing key"):  # strict: every weight or none
        fresh.load(saved | {"actor_state_dict": {}}, None, strict=True)


@pytest.mark.parametrize("recurrent", ["actor", "critic"])
def test_a_recurrent_actor_or_critic_is_refused(recurrent):
    algorithm = new_algorithm()
    getattr(algorithm, recurrent).is_recurrent = True
    with pytest.raises(UserInputError, match=r"^recurrent actors and critics are not supported$"):
        PPO(algorithm.actor, algorithm.critic, algorithm.storage)


def test_a_rollout_of_one_step_fits_the_buffer():
    buffer = RolloutBuffer(RolloutStorage("rl", NUM_ENVS, 1, observations(), [NUM_ACTIONS]))
    step = transition()
    buffer.add_transition(step)
    torch.testing.assert_close(buffer.actions[0], step.actions, rtol=0, atol=0)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA graphs need a GPU")
def test_updates_replayed_from_cuda_graphs_equal_eager_ones_and_never_wait_for_the_gpu():
    runs = []
    for graph in (False, True):
        torch.manual_seed(0)
        algorithm = new_algorithm("cuda", schedule="adaptive", desired_kl=1e-3, clip_param=0.002)
        algorithm.mini_batch_step = CapturedStep(algorithm.mini_batch_step, "cuda", enabled=graph)
        losses = []
        for _ in range(3):  # 12 mini-batch steps: 2 of warm-up, the recorded one, 9 replays
            rollout(algorithm)
            losses.append(algorithm.update())
        assert algorithm.mini_batch_step.captured == graph
        params = [p.detach().clone() for p in (*algorithm.actor.parameters(), *algorithm.critic.parameters())]
        runs.append((losses, algorithm.learning_rate, params))
        torch.cuda.set_sync_debug_mode("error")  # a step, eager or replayed, reads nothing back
        try:
            algorithm.mini_batch_step()
        finally:
            torch.cuda.set_sync_debug_mode("default")
    (eager_losses, eager_lr, eager_params), (losses, lr, params) = runs
    for ours, eager in zip(losses, eager_losses, strict=True):
        assert ours == pytest.approx(eager, rel=1e-5)
    assert lr == pytest.approx(eager_lr, rel=1e-6)
    for ours, eager in zip(params, eager_params, strict=True):
        torch.testing.assert_close(ours, eager)
