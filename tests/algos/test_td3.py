"""TD3: the clipped double-Q target, target-policy smoothing, delayed updates through Q1, exploration;
DDPG, TD3 with those three changes off: its target, critic and actor gradients by hand."""

from __future__ import annotations

import torch

from locomotion.algos import ALGORITHMS
from locomotion.algos.replay_buffer import Batch
from locomotion.algos.td3 import TD3, smoothed_target_action, td_target
from locomotion.config import TD3Config, load_task
from tests.algos.conftest import NUM_ACTIONS, OBS_DIMS, TINY


def _td3(**overrides) -> TD3:
    return TD3(TD3Config(**TINY | overrides), OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu")


def test_target_takes_the_min_of_the_two_target_critics():
    next_q = torch.tensor([[1.0, 5.0, -2.0], [3.0, 2.0, -1.0]])  # Q'_1, Q'_2 of three transitions
    rewards, bootstrap, discount = torch.tensor([1.0, 1.0, 0.0]), torch.ones(3), torch.full((3,), 0.5)
    # y = r + γ min(Q'_1, Q'_2)
    assert td_target(rewards, bootstrap, discount, next_q).tolist() == [1.5, 2.0, -1.0]


def test_smoothing_noise_is_clipped_to_c_before_the_action_range():
    target_actions = torch.tensor([[0.0, 0.0, 0.5, 0.9]])
    noise = torch.tensor([[0.5, -0.5, 0.1, 0.5]])
    smoothed = smoothed_target_action(target_actions, noise, clip=0.2, bound=1.0)
    # ε → ±0.2 first: 0.2, −0.2, 0.6 (ε within ±c passes), then 0.9 + 0.2 = 1.1 → the range's 1.0
    torch.testing.assert_close(smoothed, torch.tensor([[0.2, -0.2, 0.6, 1.0]]))


def test_actor_and_targets_update_every_d_critic_steps(batch):
    algo = _td3(policy_delay=3)
    changed = {"critic": [], "actor": [], "actor_target": [], "critic_target": []}
    for _ in range(6):
        before = {name: [p.clone() for p in getattr(algo, name).parameters()] for name in changed}
        losses = algo.update(batch)
        assert ("Loss/actor" in losses) == (algo.updates % 3 == 0)
        for name, old in before.items():
            new = getattr(algo, name).parameters()
            changed[name].append(any(not torch.equal(a, b) for a, b in zip(old, new, strict=True)))
    assert changed["critic"] == [True] * 6
    for name in ("actor", "actor_target", "critic_target"):
        assert changed[name] == [False, False, True, False, False, True], name


def test_the_actor_gradient_goes_through_q1_only(batch):
    algo = _td3()
    algo.compute_actor_loss(batch).backward()
    q1, q2 = algo.critic.q
    assert all(p.grad is None for p in q2.parameters())
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in q1.parameters())
    assert all(p.grad is not None for p in algo.actor.parameters())


def test_exploration_noise_scale_is_per_env_and_redrawn_at_reset():
    algo = _td3(exploration_std=(0.1, 0.3), action_bound=2.0)
    obs = {"policy": torch.zeros(4, OBS_DIMS["policy"])}
    actions = algo.explore(obs, reset=torch.ones(4, dtype=torch.bool))
    first = algo.noise_std.clone()
    assert ((first >= 0.2) & (first <= 0.6)).all()  # the range is in units of action_bound
    assert actions.shape == (4, NUM_ACTIONS) and actions.abs().max() <= 2.0
    assert not torch.equal(actions, algo.actor(obs["policy"]))  # π(s) plus noise
    algo.explore(obs, reset=torch.tensor([True, False, False, False]))
    assert algo.noise_std[0] != first[0] and torch.equal(algo.noise_std[1:], first[1:])


# --- DDPG: TD3 with its three changes off, and each change on its own -----------------------------

# Linear networks (no hidden layer, no normalizer) whose outputs are worked out by hand below.
LINEAR = {"actor_hidden_dims": (), "critic_hidden_dims": (), "obs_normalization": False, "batch_size": 2}
DDPG = {"twin_critics": False, "target_policy_smoothing": False, "policy_delay": 1}


def _set_linear(layer: torch.nn.Module, weight: list[list[float]], bias: list[float]) -> None:
    with torch.no_grad():
        layer.weight.copy_(torch.tensor(weight))
        layer.bias.copy_(torch.tensor(bias))


def _tiny_batch() -> Batch:
    """Two transitions; the second ends in a fall (1 − d = 0)."""
    return Batch(
        obs={
            "policy": torch.tensor([[1.0, 2.0, 3.0], [-1.0, 0.0, 1.0]]),
            "critic": torch.tensor([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]),
        },
        actions=torch.tensor([[0.5, 0.0], [0.0, -0.5]]),
        rewards=torch.tensor([1.0, -1.0]),
        bootstrap=torch.tensor([1.0, 0.0]),
        discount=torch.tensor([0.9, 0.9]),
        next_obs={"policy": torch.zeros(2, 3), "critic": torch.tensor([[1.0, 0, 0, 0], [2.0, 0, 0, 0]])},
    )


def _linear_ddpg(**overrides) -> TD3:
    """π'(s') = tanh(0) = 0; Q'(s', a') = s'_0 + 2 (a'_0 + a'_1) + 0.5; Q(s, a) = 2 a_0 − a_1."""
    algo = _td3(**LINEAR | DDPG | overrides)
    _set_linear(algo.actor.net[0], [[0.0] * 3] * 2, [0.0, 0.0])
    _set_linear(algo.actor_target.net[0], [[0.0] * 3] * 2, [0.0, 0.0])
    for q in algo.critic_target.q:
        _set_linear(q[0], [[1.0, 0, 0, 0, 2.0, 2.0]], [0.5])
    for q in algo.critic.q:
        _set_linear(q[0], [[0.0, 0, 0, 0, 2.0, -1.0]], [0.0])
    return algo


def test_the_ddpg_preset_is_td3_without_its_three_changes():
    task = load_task("go1-flat", ("algo.ddpg.gamma=0.9",))
    ddpg, td3 = task.algo.ddpg, task.algo.td3
    assert (ddpg.twin_critics, ddpg.target_policy_smoothing, ddpg.policy_delay) == (False, False, 1)
    assert (td3.twin_critics, td3.target_policy_smoothing, td3.policy_delay) == (True, True, 2)
    assert ddpg.gamma == 0.9 and ddpg.action_bound == td3.action_bound == 2.0  # the task's tuning
    assert len(TD3(ddpg, OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu").critic.q) == 1
    assert ALGORITHMS["ddpg"] is TD3


def test_the_ddpg_target_and_critic_gradient_by_hand():
    algo = _linear_ddpg()
    batch = _tiny_batch()
    # y = r + γ(1 − d) Q'(s', π'(s')):  1 + 0.9 · (1 + 0.5) = 2.35;  −1 + 0 = −1 (a fall)
    torch.testing.assert_close(algo.compute_target(batch), torch.tensor([2.35, -1.0]))
    # Q(s, a) = 2 a_0 − a_1 = [1, 0.5];  L = mean (Q − y)² = ((1 − 2.35)² + (0.5 + 1)²) / 2 = 2.03625
    loss = algo.compute_critic_loss(batch)
    torch.testing.assert_close(loss, torch.tensor(2.03625))
    # ∂L/∂w = (2/B) Σ_i (Q − y)_i x_i, x = [s, a]:  −1.35 · [1, 0, 0, 0, 0.5, 0] + 1.5 · [0, 1, 0, 0, 0, −0.5]
    loss.backward()
    (q,) = algo.critic.q
    torch.testing.assert_close(q[0].weight.grad, torch.tensor([[-1.35, 1.5, 0, 0, -0.675, -0.75]]))
    torch.testing.assert_close(q[0].bias.grad, torch.tensor([-1.35 + 1.5]))


def test_the_ddpg_actor_gradient_by_hand():
    algo = _linear_ddpg()
    # L = −mean Q(s, π(s)), π(s) = tanh(W s + b) with W = 0, b = 0: tanh' = 1, so
    # ∂L/∂b = −w_a = [−2, 1] and ∂L/∂W = −w_a ⊗ mean_i s_i = −[2, −1] ⊗ [0, 1, 2]
    loss = algo.compute_actor_loss(_tiny_batch())
    torch.testing.assert_close(loss, torch.tensor(0.0))
    loss.backward()
    layer = algo.actor.net[0]
    torch.testing.assert_close(layer.bias.grad, torch.tensor([-2.0, 1.0]))
    torch.testing.assert_close(layer.weight.grad, torch.tensor([[0.0, -2.0, -4.0], [0.0, 1.0, 2.0]]))


def test_twin_critics_take_the_smaller_target_and_smoothing_moves_the_target_action():
    batch = _tiny_batch()
    twin = _linear_ddpg(twin_critics=True)
    _set_linear(twin.critic_target.q[1][0], [[1.0, 0, 0, 0, 2.0, 2.0]], [-0.5])  # Q'_2 = Q'_1 − 1
    # y = r + γ(1 − d) min(Q'_1, Q'_2) = 1 + 0.9 · (1.5 − 1) = 1.45;  −1
    torch.testing.assert_close(twin.compute_target(batch), torch.tensor([1.45, -1.0]))
    # smoothing: ã' = clip(0 + clip(ε, −c, c), ±1) with c = 0.1 and σ ≫ c: each entry is ±0.1, so
    # Q'(s', ã') = s'_0 + 0.5 + 2 (ã'_0 + ã'_1) ∈ s'_0 + 0.5 + {−0.4, 0, 0.4}
    smooth = _linear_ddpg(target_policy_smoothing=True, smoothing_std=1e3, smoothing_clip=0.1)
    next_q = (smooth.compute_target(batch)[0] - 1.0) / 0.9 - 1.5
    assert min(abs(next_q - v) for v in (-0.4, 0.0, 0.4)) < 1e-5


def test_ddpg_updates_the_actor_and_targets_at_every_critic_update(batch):
    algo = _td3(**DDPG)
    for _ in range(3):
        before = [p.clone() for p in algo.actor_target.parameters()]
        assert "Loss/actor" in algo.update(batch)
        assert any(not torch.equal(a, b) for a, b in zip(before, algo.actor_target.parameters(), strict=True))
