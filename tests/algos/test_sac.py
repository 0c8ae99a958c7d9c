"""SAC: the tanh-squashed log-probability, one sample in the soft target, and the temperature."""

from __future__ import annotations

import itertools
import math

import pytest
import torch
from torch import nn

from locomotion.algos.sac import (
    SAC,
    Temperature,
    actor_loss,
    soft_td_target,
    squashed_gaussian,
    temperature_loss,
)
from locomotion.config import SACConfig
from tests.algos.conftest import NUM_ACTIONS, OBS_DIMS, TINY, FixedCritics, two_transitions


def _sac(**overrides) -> SAC:
    return SAC(SACConfig(**TINY | overrides), OBS_DIMS, NUM_ACTIONS, 4, "critic", "cpu")


def _log_prob_1d(u: torch.Tensor, mean: float, std: float, bound: float) -> tuple[torch.Tensor, torch.Tensor]:
    """squashed_gaussian for one action dimension at pre-tanh points u [N]: actions [N], log π [N]."""
    mean_, log_std = torch.full_like(u, mean)[:, None], torch.full_like(u, math.log(std))[:, None]
    actions, log_prob = squashed_gaussian(mean_, log_std, ((u - mean) / std)[:, None], bound)
    return actions[:, 0], log_prob


def test_tanh_log_prob_matches_a_numerical_check():
    bound, mean, std = 2.0, 0.3, 0.7
    u = torch.linspace(-4.0, 4.0, 401, dtype=torch.float64)
    actions, log_prob = _log_prob_1d(u, mean, std, bound)
    torch.testing.assert_close(actions, bound * torch.tanh(u))
    # Change of variables with a finite-difference Jacobian: log p(a) = log N(u; μ, σ) − log |da/du|
    h = 1e-6
    da_du = bound * (torch.tanh(u + h) - torch.tanh(u - h)) / (2 * h)
    expected = torch.distributions.Normal(mean, std).log_prob(u) - da_du.log()
    torch.testing.assert_close(log_prob, expected, rtol=1e-6, atol=1e-6)

    # And the density integrates to 1 over (−bound, bound).
    a = torch.linspace(-bound, bound, 20001, dtype=torch.float64)[1:-1]
    _, log_prob = _log_prob_1d(torch.atanh(a / bound), mean, std, bound)
    assert torch.trapezoid(log_prob.exp(), a).item() == pytest.approx(1.0, abs=1e-4)


class _RecordingCritic(nn.Module):
    """Q'_1(s, a) = Σa and Q'_2 = Σa + 1, keeping the actions it was asked about."""

    def __init__(self):
        super().__init__()
        self.seen: list[torch.Tensor] = []

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        self.seen.append(actions)
        return torch.stack([actions.sum(1), actions.sum(1) + 1])


def test_the_target_uses_one_sample_for_the_q_and_entropy_terms(batch):
    algo = _sac(init_temperature=0.5)
    algo.critic_target = _RecordingCritic()
    y = algo.compute_target(batch)
    (actions,) = algo.critic_target.seen
    # log π of exactly the actions the critic saw: invert a = bound · tanh(μ + σε) for ε
    mean, log_std = algo.distribution(batch.next_obs["policy"])
    eps = (torch.atanh(actions / algo.actor.bound) - mean) / log_std.exp()
    _, log_prob = squashed_gaussian(mean, log_std, eps, algo.actor.bound)
    # y = r + γ(1 − d)(min(Q'_1, Q'_2) − α log π(ã'|s'))
    expected = batch.rewards + batch.discount * batch.bootstrap * (actions.sum(1) - 0.5 * log_prob)
    torch.testing.assert_close(y, expected, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize(("log_prob", "direction"), [(5.0, 1), (-5.0, -1)])
def test_alpha_moves_toward_the_target_entropy(log_prob, direction):
    # H̄ = −2. An entropy −log π of −5 is below it: α must rise; of +5, above it: α must fall.
    temperature = Temperature(0.1)
    optimizer = torch.optim.Adam(temperature.parameters(), lr=0.05)
    alphas = [temperature().item()]
    for _ in range(3):
        optimizer.zero_grad()
        temperature_loss(temperature.log_alpha, torch.full((8,), log_prob), target_entropy=-2.0).backward()
        optimizer.step()
        alphas.append(temperature().item())
    assert all(direction * (new - old) > 0 for old, new in itertools.pairwise(alphas))


def test_an_update_lowers_alpha_while_the_entropy_is_above_the_target(batch):
    algo = _sac(init_temperature=0.1)
    losses = algo.update(batch)
    assert losses["Policy/entropy"] > algo.target_entropy == -NUM_ACTIONS
    assert losses["Policy/alpha"] < 0.1


def test_losses_by_value():
    q = torch.tensor([[1.0, 4.0], [3.0, 2.0]])  # Q_1, Q_2 of two samples
    log_prob = torch.tensor([0.5, -1.0])
    # actor: mean(α log π − min_j Q_j) = mean(0.2 · 0.5 − 1, 0.2 · (−1) − 2) = mean(−0.9, −2.2) = −1.55
    assert actor_loss(q, log_prob, torch.tensor(0.2)).item() == pytest.approx(-1.55)
    # temperature: −mean(α (log π + H̄)) = −0.5 · mean(1 − 2, −3 − 2) = −0.5 · (−3) = 1.5
    log_alpha = torch.tensor(math.log(0.5), requires_grad=True)
    loss = temperature_loss(log_alpha, torch.tensor([1.0, -3.0]), target_entropy=-2.0)
    assert loss.item() == pytest.approx(1.5)
    loss.backward()
    assert log_alpha.grad.item() == pytest.approx(1.5)  # d/d log α of −α · (−3): α falls, entropy is high
    # target: r + γ(1 − d)(min_j Q'_j − α log π) = 1 + 0.9 (1 − 0.2 · 0.5) = 1.81; a termination: r alone
    y = soft_td_target(
        torch.tensor([1.0, 0.5]),
        torch.tensor([1.0, 0.0]),
        torch.tensor([0.9, 0.9]),
        next_q=q,
        next_log_prob=torch.tensor([0.5, 0.5]),
        alpha=torch.tensor(0.2),
    )
    torch.testing.assert_close(y, torch.tensor([1.81, 0.5]))


def _log_prob_of(algo: SAC, distribution: tuple, actions: torch.Tensor) -> torch.Tensor:
    """log π(a|s) [B] of actions sampled from (μ, log σ), by inverting a = bound · tanh(μ + σε) for ε."""
    mean, log_std = distribution
    eps = (torch.atanh(actions / algo.actor.bound) - mean) / log_std.exp()
    return squashed_gaussian(mean, log_std, eps, algo.actor.bound)[1]


def test_the_actor_step_minimizes_alpha_log_pi_minus_the_smaller_q_and_tunes_alpha(batch):
    algo = _sac(init_temperature=0.5)
    algo.critic = _RecordingCritic()  # Q_1 = Σa, Q_2 = Σa + 1: the smaller is Σa
    with torch.no_grad():
        distribution = algo.distribution(batch.obs["policy"])  # the step then moves the actor
    losses = algo.actor_step(batch)
    (actions,) = algo.critic.seen
    log_prob = _log_prob_of(algo, distribution, actions.detach())
    # L(θ) = mean(α log π(ã|s) − min_j Q_j(s, ã)) with α = 0.5
    expected_actor = (0.5 * log_prob - actions.sum(1)).mean()
    # L(α) = −mean(α (log π(ã|s) + H̄)) with H̄ = −|A| = −2, on the same samples
    expected_temperature = -(0.5 * (log_prob - NUM_ACTIONS)).mean()
    torch.testing.assert_close(losses["Loss/actor"], expected_actor.detach(), rtol=1e-4, atol=1e-4)
    torch.testing.assert_close(
        losses["Loss/temperature"], expected_temperature.detach(), rtol=1e-4, atol=1e-4
    )
    torch.testing.assert_close(losses["Policy/entropy"], -log_prob.mean().detach(), rtol=1e-4, atol=1e-4)


def test_the_critic_loss_regresses_both_critics_on_the_soft_target():
    batch = two_transitions()
    algo = _sac(init_temperature=0.2)
    algo.critic_target = _RecordingCritic()
    algo.critic = FixedCritics(torch.tensor([[1.0, 1.0], [2.0, 0.0]]))
    loss = algo.compute_critic_loss(batch)
    (next_actions,) = algo.critic_target.seen
    log_prob = _log_prob_of(algo, algo.distribution(batch.next_obs["policy"]), next_actions)
    # y = r + γ(1 − d)(Σã' − 0.2 log π(ã'|s')): the second transition ended in a fall, y = r = 0.5
    y = torch.tensor([1.0, 0.5]) + torch.tensor([0.9, 0.0]) * (next_actions.sum(1) - 0.2 * log_prob)
    # L = mean_b (1 − y_b)² + mean_b (Q_2 − y_b)², Q_1 = (1, 1), Q_2 = (2, 0)
    expected = ((1 - y).square().mean() + (torch.tensor([2.0, 0.0]) - y).square().mean()).detach()
    torch.testing.assert_close(loss, expected, rtol=1e-4, atol=1e-4)


def test_the_actor_outputs_mean_and_a_log_std_squashed_into_its_range():
    torch.manual_seed(0)  # the sampled actions below: not whatever the tests before left the generator at
    algo = _sac(log_std_range=(-5.0, 2.0))
    with torch.no_grad():
        for p in algo.actor.parameters():
            p.zero_()
        # outputs (μ_1, μ_2, x_1, x_2) = (0.3, −0.2, 0, atanh 0.5) for every observation
        algo.actor.net[-1].bias.copy_(torch.tensor([0.3, -0.2, 0.0, math.atanh(0.5)]))
    mean, log_std = algo.distribution(torch.zeros(3, OBS_DIMS["policy"]))
    torch.testing.assert_close(mean, torch.tensor([[0.3, -0.2]] * 3))
    # log σ = −5 + 3.5 (tanh x + 1): −5 + 3.5 = −1.5 and −5 + 3.5 · 1.5 = 0.25
    torch.testing.assert_close(log_std, torch.tensor([[-1.5, 0.25]] * 3))
    # explore draws ã = bound · tanh(μ + σ ε): around tanh(0.3) and tanh(−0.2), σ = e^−1.5 and e^0.25
    actions = algo.explore(
        {"policy": torch.zeros(4000, OBS_DIMS["policy"])}, torch.ones(4000, dtype=torch.bool)
    )
    assert actions.abs().max() < algo.actor.bound
    u = torch.atanh(actions)
    torch.testing.assert_close(u.mean(0), torch.tensor([0.3, -0.2]), atol=0.05, rtol=0)
    torch.testing.assert_close(u.std(0), torch.tensor([math.exp(-1.5), math.exp(0.25)]), atol=0.03, rtol=0)


def test_the_first_temperature_step_moves_log_alpha_by_its_learning_rate(batch):
    # Adam's first step is lr · g / |g| per parameter: log α moves by exactly lr, down here (the
    # entropy of a fresh actor is above H̄ = −2)
    algo = _sac(init_temperature=0.1, temperature_learning_rate=0.01)
    algo.actor_step(batch)
    assert algo.temperature.log_alpha.item() == pytest.approx(math.log(0.1) - 0.01, abs=1e-6)


def test_the_actor_heads_split_into_mean_and_log_std_for_any_number_of_actions():
    algo = SAC(SACConfig(**TINY), OBS_DIMS, 3, 4, "critic", "cpu")
    mean, log_std = algo.distribution(torch.zeros(5, OBS_DIMS["policy"]))
    assert mean.shape == log_std.shape == (5, 3)
    actions, log_prob = algo.sample(torch.zeros(5, OBS_DIMS["policy"]))
    assert actions.shape == (5, 3) and log_prob.shape == (5,)
