"""The Stable-Baselines3 adapter: a few hundred steps of SB3's PPO on the CPU, and timeouts handed
to SB3 as truncations with an observation to bootstrap from."""

from __future__ import annotations

import numpy as np
import torch
from stable_baselines3 import PPO

from locomotion.gym import make_vec
from locomotion.gym.sb3 import Sb3VecEnv


def test_sb3_ppo_trains_through_the_adapter():
    env = Sb3VecEnv(make_vec("go1-flat", 8, device="cpu", arrays="numpy"))
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=32,
        batch_size=128,
        n_epochs=1,
        policy_kwargs={"net_arch": [32, 32]},
        device="cpu",
        seed=0,
    )
    model.learn(total_timesteps=512)  # 2 rollouts of 32 steps of 8 envs, and their updates
    assert model.num_timesteps == 512
    actions, _ = model.predict(env.reset(), deterministic=True)
    assert actions.shape == (8, 12) and np.isfinite(actions).all()


def test_a_timeout_is_a_truncation_with_its_episodes_last_observation():
    quiet = ("observations.policy.noise=false",)  # so that two envs' observations can be compared
    env = Sb3VecEnv(make_vec("go1-flat", 2, device="cpu", overrides=(*quiet, "episode_length_s=0.1")))
    longer = Sb3VecEnv(make_vec("go1-flat", 2, device="cpu", overrides=quiet))  # same seed, no timeout
    env.seed(5), longer.seed(5)
    obs, _ = env.reset(), longer.reset()
    zeros = np.zeros((2, 12), dtype=np.float32)
    for _ in range(4):
        obs, _, dones, infos = env.step(zeros)
        longer.step(zeros)
        assert not dones.any() and infos == [{}, {}]
    obs, _, dones, infos = env.step(zeros)
    last = longer.step(zeros)[0]  # what the episode's fifth step observed, had it gone on
    assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)
    for i, info in enumerate(infos):
        np.testing.assert_array_equal(info["terminal_observation"], last[i])
    assert not np.array_equal(obs, last)  # the step returns the next episode's first


def test_a_fall_has_its_last_observation_and_does_not_bootstrap_even_on_a_time_limits_last_step():
    env = Sb3VecEnv(make_vec("go1-flat", 2, device="cpu", overrides=("episode_length_s=0.04",)))
    env.seed(0)
    env.reset()
    zeros = np.zeros((2, 12), dtype=np.float32)
    env.step(zeros)
    env.venv.env.sim.qpos[0, 3:7] = torch.tensor([0.0, 1.0, 0.0, 0.0])  # env 0 falls in the last step
    _, _, dones, infos = env.step(zeros)
    assert dones.all()
    assert infos[0]["TimeLimit.truncated"] is False and infos[1]["TimeLimit.truncated"] is True
    assert all(info["terminal_observation"].shape == (env.observation_space.shape[0],) for info in infos)
