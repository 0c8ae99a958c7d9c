"""TD3: the clipped double-Q target, target-policy smoothing, delayed updates through Q1, exploration."""

from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from locomotion.algos.replay_buffer import Batch
from locomotion.algos.td3 import TD3, actor_loss, smoothed_target_action, td_target
from locomotion.config import TD3Config
from tests.algos.conftest import NUM_ACTIONS, OBS_DIMS, TINY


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


def _tiny_batch() -> Batch:
    g = torch.Generator().manual_seed(0)
    groups = lambda: {k: torch.randn(2, d, generator=g) for k, d in OBS_DIMS.items()}  # noqa: E731
    return Batch(
        obs=groups(),
        actions=torch.zeros(2, NUM_ACTIONS),
        rewards=torch.tensor([1.0, 0.5]),
        bootstrap=torch.tensor([1.0, 0.0]),
        discount=torch.tensor([0.9, 0.9]),
        next_obs=groups(),
    )


def test_the_actor_loss_is_minus_the_mean_q1():
    assert actor_loss(torch.tensor([1.0, 2.0, 6.0])).item() == -3.0
    algo = _td3()
    _constant_actor(algo, algo.actor, [0.5, -1.0])
    algo.critic = _LinearCritic()
    # π(s) = (tanh 0.5, −tanh 1) for both samples; L = −Q_1 = −(tanh 0.5 − 2 tanh 1) = 1.06107
    loss = algo.compute_actor_loss(_tiny_batch())
    assert loss.item() == pytest.approx(2 * math.tanh(1.0) - math.tanh(0.5), rel=1e-5)
    # and the actor step moves π(s) up Q_1's gradient (1, 2): both actions grow
    before = algo.actor(_tiny_batch().obs["policy"])
    algo.actor_step(_tiny_batch())
    assert (algo.actor(_tiny_batch().obs["policy"]) > before).all()


def test_the_critic_loss_regresses_both_critics_on_the_clipped_double_q_target():
    algo = _td3(smoothing_std=0.0)  # no smoothing noise: ã' = π'(s')
    _constant_actor(algo, algo.actor_target, [math.atanh(0.5), math.atanh(-0.2)])  # π'(s') = (0.5, −0.2)
    algo.critic_target = _LinearCritic()  # Q'_1 = 0.5 − 0.4 = 0.1, Q'_2 = 1.1
    algo.critic = _FixedQ(torch.tensor([[1.0, 1.0], [2.0, 0.0]]))
    # y = r + γ(1 − d) min_j Q'_j = (1 + 0.9 · 0.1, 0.5) = (1.09, 0.5)
    # L = mean((1 − 1.09)², (1 − 0.5)²) + mean((2 − 1.09)², (0 − 0.5)²)
    #   = (0.0081 + 0.25) / 2 + (0.8281 + 0.25) / 2 = 0.12905 + 0.53905 = 0.6681
    assert algo.compute_critic_loss(_tiny_batch()).item() == pytest.approx(0.6681, rel=1e-5)


class _FixedQ(nn.Module):
    def __init__(self, q: torch.Tensor):
        super().__init__()
        self.q = q

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.q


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
