"""Timeouts bootstrap and terminations do not: rsl_rl's GAE on our adapter's dones and time_outs."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
import rsl_rl.algorithms
import torch
from rsl_rl.models import MLPModel
from rsl_rl.storage import RolloutStorage
from tensordict import TensorDict

import locomotion.algos.ppo
from locomotion.env.env import StepResult
from locomotion.train.vecenv import RslRlVecEnv

GAMMA, LAM, VALUE = 0.9, 0.8, 1.0


class ScriptedEnv(SimpleNamespace):
    """Two envs, reward 1 per step; at step 1 env 0 times out and env 1 falls."""

    def __init__(self):
        super().__init__(num_envs=2, num_actions=1, max_episode_steps=10, device="cpu", cfg={}, t=0)
        self.episode_length = torch.zeros(2, dtype=torch.long)
        self.obs = TensorDict({"policy": torch.zeros(2, 1)}, batch_size=[2])

    def step(self, actions):
        end = self.t == 1
        self.t += 1
        return StepResult(
            obs=self.obs,
            reward=torch.ones(2),
            terminated=torch.tensor([False, end]),
            truncated=torch.tensor([end, False]),
        )


# rsl_rl's PPO, and ours, which writes the rollout at a position held on the device
@pytest.mark.parametrize("PPO", [rsl_rl.algorithms.PPO, locomotion.algos.ppo.PPO])
def test_gae_bootstraps_timeouts_but_not_terminations(PPO):
    vecenv = RslRlVecEnv(ScriptedEnv())
    obs = vecenv.get_observations()
    groups = {"actor": ["policy"], "critic": ["policy"]}
    actor = MLPModel(
        obs, groups, "actor", 1, hidden_dims=[4], distribution_cfg={"class_name": "GaussianDistribution"}
    )
    critic = MLPModel(obs, groups, "critic", 1, hidden_dims=[4])
    last = critic.mlp[-1]
    torch.nn.init.zeros_(last.weight)
    torch.nn.init.constant_(last.bias, VALUE)  # V(s) = 1 everywhere
    storage = RolloutStorage("rl", 2, 3, obs, [1], "cpu")
    ppo = PPO(actor, critic, storage, gamma=GAMMA, lam=LAM)
    for _ in range(3):
        actions = ppo.act(obs)
        obs, rewards, dones, extras = vecenv.step(actions)
        ppo.process_env_step(obs, rewards, dones, extras)
    ppo.compute_returns(obs)

    # Env 0 (timeout at t=1): r₁ ← 1 + γV = 1.9, and no bootstrap across the episode boundary.
    #   A₂ = 1 + γ·1 − 1 = 0.9;  A₁ = 1.9 − 1 = 0.9;  A₀ = (1 + 0.9 − 1) + γλ·A₁ = 0.9 + 0.648 = 1.548
    # Env 1 (fall at t=1): r₁ stays 1.
    #   A₂ = 0.9;  A₁ = 1 − 1 = 0;  A₀ = 0.9 + γλ·0 = 0.9
    # Returns R = A + V.
    expected = torch.tensor([[2.548, 1.9], [1.9, 1.0], [1.9, 1.9]])
    torch.testing.assert_close(ppo.storage.returns[:, :, 0], expected, rtol=0, atol=1e-5)
    assert ppo.storage.dones[1, :, 0].tolist() == [1, 1]
    torch.testing.assert_close(ppo.storage.rewards[:, :, 0], torch.tensor([[1.0, 1], [1.9, 1], [1, 1]]))


@pytest.mark.parametrize("end", ["terminated", "truncated"])
def test_adapter_reports_both_as_done(end):
    env = ScriptedEnv()
    env.t = 1
    _, _, dones, extras = RslRlVecEnv(env).step(torch.zeros(2, 1))
    assert dones.tolist() == [True, True]
    assert extras["time_outs"].tolist() == [True, False]
