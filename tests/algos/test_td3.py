"""TD3: the clipped double-Q target, target-policy smoothing, delayed updates through Q1, exploration;
DDPG, TD3 with those three changes off: its target, critic and actor gradients by hand."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from locomotion.algos import ALGORITHMS
from locomotion.algos.replay_buffer import Batch
from locomotion.algos.td3 import (
    TD3,
    actor_loss,
    categorical_projection,
    distributional_critic_loss,
    lower_valued,
    smoothed_target_action,
    td_target,
)
from locomotion.config import TD3Config, load_task
from tests.algos.conftest import NUM_ACTIONS, OBS_DIMS, TINY, FixedCritics, two_transitions


def _td3(**overrides) -> TD3:
    return TD3(TD3Config(**TINY | overrides), OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu")


def test_target_takes_the_min_of_the_two_target_critics():
    next_q = torch.tensor([[1.0, 5.0, -2.0], [3.0, 2.0, -1.0]])  # Q'_1, Q'_2 of three transitions
    rewards, bootstrap, discount = torch.tensor([1.0, 1.0, 0.0]), torch.ones(3), torch.full((3,), 0.5)
    # y = r + γ min(Q'_1, Q'_2)
    assert td_target(rewards, bootstrap, discount, next_q).tolist() == [1.5, 2.0, -1.0]


def test_smoothing_noise_is_clipped_to_c_before_the_action_range():
    target_actions = torch.tensor([[0.0, 0.0, 0.5, 0.9, -0.9]])
    noise = torch.tensor([[0.5, -0.5, 0.1, 0.5, -0.5]])
    smoothed = smoothed_target_action(target_actions, noise, clip=0.2, bound=1.0)
    # ε → ±0.2 first: 0.2, −0.2, 0.6 (ε within ±c passes), then 0.9 + 0.2 = 1.1 → the range's 1.0,
    # and −1.1 → −1.0
    torch.testing.assert_close(smoothed, torch.tensor([[0.2, -0.2, 0.6, 1.0, -1.0]]))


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
    assert ALGORITHMS["ddpg"].load() is TD3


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


class _LinearCritic(nn.Module):
    """Q_1(s, a) = a · (1, 2), Q_2 = Q_1 + 1, whatever s; keeps the actions it was asked about."""

    def __init__(self):
        super().__init__()
        self.seen: list[torch.Tensor] = []

    def q1(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        self.seen.append(actions)
        return actions @ torch.tensor([1.0, 2.0])

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        q1 = self.q1(obs, actions)
        return torch.stack([q1, q1 + 1])


def _constant_actor(algo: TD3, actor: nn.Module, pre_tanh: list[float]) -> None:
    """Make `actor` output bound · tanh(pre_tanh) for every observation: zero weights, that last bias."""
    with torch.no_grad():
        for p in actor.parameters():
            p.zero_()
        actor.net[-1].bias.copy_(torch.tensor(pre_tanh))


def test_the_actor_loss_is_minus_the_mean_q1():
    assert actor_loss(torch.tensor([1.0, 2.0, 6.0])).item() == -3.0
    algo = _td3()
    _constant_actor(algo, algo.actor, [0.5, -1.0])
    algo.critic = _LinearCritic()
    # π(s) = (tanh 0.5, −tanh 1) for both samples; L = −Q_1 = −(tanh 0.5 − 2 tanh 1) = 1.06107
    loss = algo.compute_actor_loss(two_transitions())
    assert loss.item() == pytest.approx(2 * math.tanh(1.0) - math.tanh(0.5), rel=1e-5)
    # and the actor step moves π(s) up Q_1's gradient (1, 2): both actions grow
    before = algo.actor(two_transitions().obs["policy"])
    algo.actor_step(two_transitions())
    assert (algo.actor(two_transitions().obs["policy"]) > before).all()


def test_the_critic_loss_regresses_both_critics_on_the_clipped_double_q_target():
    algo = _td3(smoothing_std=0.0)  # no smoothing noise: ã' = π'(s')
    _constant_actor(algo, algo.actor_target, [math.atanh(0.5), math.atanh(-0.2)])  # π'(s') = (0.5, −0.2)
    algo.critic_target = _LinearCritic()  # Q'_1 = 0.5 − 0.4 = 0.1, Q'_2 = 1.1
    algo.critic = FixedCritics(torch.tensor([[1.0, 1.0], [2.0, 0.0]]))
    # y = r + γ(1 − d) min_j Q'_j = (1 + 0.9 · 0.1, 0.5) = (1.09, 0.5)
    # L = mean((1 − 1.09)², (1 − 0.5)²) + mean((2 − 1.09)², (0 − 0.5)²)
    #   = (0.0081 + 0.25) / 2 + (0.8281 + 0.25) / 2 = 0.12905 + 0.53905 = 0.6681
    assert algo.compute_critic_loss(two_transitions()).item() == pytest.approx(0.6681, rel=1e-5)


def test_target_smoothing_noise_is_scaled_and_clipped_in_units_of_the_action_bound():
    # bound 2: σ = 0.2 · 2 = 0.4, c = 0.5 · 2 = 1.0, about a target action of 0
    algo = _td3(action_bound=2.0, smoothing_std=0.2, smoothing_clip=0.5)
    _constant_actor(algo, algo.actor_target, [0.0, 0.0])
    algo.critic_target = _LinearCritic()
    n = 4000
    g = torch.Generator().manual_seed(0)
    groups = lambda: {k: torch.randn(n, d, generator=g) for k, d in OBS_DIMS.items()}  # noqa: E731
    ones = torch.ones(n)
    algo.compute_target(Batch(groups(), torch.zeros(n, NUM_ACTIONS), ones, ones, ones, groups()))
    noise = algo.critic_target.seen[-1]
    assert noise.abs().max() <= 1.0 and noise.abs().max() > 0.99  # 2.5 σ: some draws are clipped
    assert noise.std().item() == pytest.approx(0.4, rel=0.05)


def test_exploration_adds_gaussian_noise_of_each_envs_scale_within_the_bound():
    n = 4000  # envs
    config = TD3Config(**TINY, exploration_std=(0.25, 0.25), action_bound=2.0)  # σ = 0.25 · 2 = 0.5
    algo = TD3(config, OBS_DIMS, NUM_ACTIONS, n, "critic", "cpu")
    _constant_actor(algo, algo.actor, [math.atanh(0.75), math.atanh(-0.75)])  # π(s) = (1.5, −1.5)
    torch.manual_seed(0)
    actions = algo.explore({"policy": torch.zeros(n, OBS_DIMS["policy"])}, torch.ones(n, dtype=torch.bool))
    # a = clip(π(s) + σ ε, ±2): a sixth of the draws pass the bound (ε > 1) and stop at it
    assert actions[:, 0].max() == 2.0 and actions[:, 1].min() == -2.0 and actions.abs().max() == 2.0
    assert 0.12 < (actions[:, 0] == 2.0).float().mean() < 0.2
    # below the bound the draws are N(π(s), σ²): quartiles at π(s) ± 0.674 σ
    quartiles = torch.quantile(actions[:, 0], torch.tensor([0.25, 0.5]))
    torch.testing.assert_close(quartiles, torch.tensor([1.5 - 0.674 * 0.5, 1.5]), atol=0.03, rtol=0)
    quartiles = torch.quantile(actions[:, 1], torch.tensor([0.5, 0.75]))
    torch.testing.assert_close(quartiles, torch.tensor([-1.5, -1.5 + 0.674 * 0.5]), atol=0.03, rtol=0)


# --- the distributional (C51) critic ---------------------------------------------------------------

SUPPORT = torch.tensor([-2.0, 0.0, 2.0])  # v_min −2, Δz 2


def test_the_projection_moves_each_atom_and_splits_its_mass_between_its_neighbours():
    probs = torch.tensor([[0.2, 0.5, 0.3]]).expand(5, 3)
    rewards = torch.tensor([1.0, 0.5, 1.0, -5.0, 5.0])
    bootstrap = torch.tensor([1.0, 0.0, 1.0, 1.0, 1.0])  # the second ends in a fall
    discount = torch.tensor([1.0, 1.0, 0.5, 0.5, 1.0])
    target = categorical_projection(probs, SUPPORT, rewards, bootstrap, discount)
    expected = [
        # r + z = −1, 1, 3 → 2, at b = (T z + 2) / 2 = 0.5, 1.5, 2: half of 0.2 to atoms 0 and 1, half
        # of 0.5 to atoms 1 and 2, 0.3 to atom 2
        [0.1, 0.35, 0.55],
        # a fall: every atom moves to r = 0.5, b = 1.25, a quarter of the way from atom 1 to atom 2
        [0.0, 0.75, 0.25],
        # r + γ z = 0, 1, 2: atoms 0 and 2 land on atoms 1 and 2, atom 1 halfway between them
        [0.0, 0.45, 0.55],
        # r + γ z = −6, −5, −4: all below v_min, clipped to it
        [1.0, 0.0, 0.0],
        # r + z = 3, 5, 7: all above v_max, clipped to it
        [0.0, 0.0, 1.0],
    ]
    torch.testing.assert_close(target, torch.tensor(expected))


def test_of_two_target_distributions_the_lower_valued_gives_the_target():
    probs = torch.tensor(
        [
            [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],  # critic 1: values −2, 2
            [[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]],  # critic 2: values 0, 0
        ]
    )
    torch.testing.assert_close(lower_valued(probs, SUPPORT), torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]))


def test_the_distributional_critic_loss_is_the_cross_entropy_summed_over_critics():
    target = torch.tensor([[0.0, 1.0, 0.0]])
    # logits (0, ln 2, 0): p = (1/4, 1/2, 1/4), so −log p_1 = ln 2; uniform logits: ln 3
    logits = torch.tensor([[[0.0, math.log(2.0), 0.0]], [[5.0, 5.0, 5.0]]])
    loss = distributional_critic_loss(logits, target)
    torch.testing.assert_close(loss, torch.tensor(math.log(2.0) + math.log(3.0)))


def _c51(**overrides) -> TD3:
    return _td3(distributional=True, num_atoms=3, value_range=(-2.0, 2.0), **overrides)


def test_a_distributional_critic_gives_logits_per_atom_and_the_actor_their_value():
    algo = _c51()
    batch = two_transitions()
    assert algo.critic(batch.obs["critic"], batch.actions).shape == (2, 2, 3)
    torch.testing.assert_close(algo.support, SUPPORT)
    with torch.no_grad():  # Q_1's logits (0, 0, ln 2): p = (1/4, 1/4, 1/2), value −2/4 + 2/2 = 0.5
        last = algo.critic.q[0][-1]
        last.weight.zero_()
        last.bias.copy_(torch.tensor([0.0, 0.0, math.log(2.0)]))
    torch.testing.assert_close(algo.compute_actor_loss(batch), torch.tensor(-0.5))


def test_a_distributional_critic_learns_its_target_and_the_actor_goes_through_q1_only(batch):
    algo = _c51(policy_delay=1, critic_learning_rate=1e-2)
    first = algo.compute_critic_loss(batch)
    for _ in range(50):
        losses = algo.update(batch)
    assert losses["Loss/critic"] < first - 0.1 and torch.isfinite(losses["Loss/actor"])
    algo.critic.zero_grad(set_to_none=True)
    algo.compute_actor_loss(batch).backward()
    q1, q2 = algo.critic.q
    assert all(p.grad is None for p in q2.parameters())
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in q1.parameters())
