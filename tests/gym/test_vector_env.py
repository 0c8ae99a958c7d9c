"""`locomotion.gym.make_vec`: Gymnasium's checks where they apply to a vector env, torch and numpy
I/O, terminations kept apart from truncations, same-step autoreset, and the observations of
`LocomotionEnv` for the same seed."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.utils.passive_env_checker import check_obs, check_space, data_shares_objects
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from locomotion.config import load_task
from locomotion.env.env import LocomotionEnv
from locomotion.errors import UserInputError
from locomotion.gym import make_vec

NUM_ENVS = 4


@pytest.fixture(scope="module")
def numpy_envs():
    return make_vec("go1-flat", NUM_ENVS, device="cpu", arrays="numpy")


def test_gymnasium_checks_of_spaces_seeding_and_returned_data(numpy_envs):
    envs = numpy_envs
    assert envs.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP
    for space, single, kind in (
        (envs.observation_space, envs.single_observation_space, "observation"),
        (envs.action_space, envs.single_action_space, "action"),
    ):
        check_space(single, kind, lambda box: None)  # a Box of finite shape and a numpy dtype
        assert space == batch_space(single, NUM_ENVS)
    obs, info = envs.reset(seed=7)
    check_obs(obs, envs.observation_space, "reset")
    assert set(info) == {"critic"} and info["critic"].shape[0] == NUM_ENVS
    actions = envs.action_space.sample()
    step = envs.step(actions)
    check_obs(step[0], envs.observation_space, "step")
    reward, terminated, truncated = step[1:4]
    assert reward.dtype == np.float32 and reward.shape == (NUM_ENVS,)
    assert terminated.dtype == truncated.dtype == np.bool_ and not truncated.any()
    assert not data_shares_objects((obs, info), (step[0], step[4]))  # fresh data every call
    again = envs.reset(seed=7)  # a seeded reset is deterministic, and so is the step after it
    assert data_equivalence(again, (obs, info), exact=True)
    assert data_equivalence(envs.step(actions), step, exact=True)


@pytest.mark.parametrize("arrays", ["torch", "numpy"])
def test_observations_equal_the_envs_for_the_same_seed(arrays):
    envs = make_vec("go1-flat", NUM_ENVS, device="cpu", seed=3, arrays=arrays)
    # make_vec keeps final observations, without drawing from the env's generator
    reference = LocomotionEnv(load_task("go1-flat"), NUM_ENVS, device="cpu", seed=3)
    as_torch = torch.as_tensor  # numpy arrays in, torch tensors out; a torch tensor passes as it is

    def same(got, expected):
        assert isinstance(got, np.ndarray if arrays == "numpy" else torch.Tensor)
        torch.testing.assert_close(as_torch(got), expected, rtol=0, atol=0)

    obs, info = envs.reset()
    expected = reference.reset()
    same(obs, expected["policy"])
    same(info["critic"], expected["critic"])
    generator = torch.Generator().manual_seed(0)
    for _ in range(20):
        actions = torch.randn(NUM_ENVS, reference.num_actions, generator=generator)
        obs, reward, terminated, truncated, info = envs.step(
            actions.numpy() if arrays == "numpy" else actions
        )
        result = reference.step(actions)
        same(obs, result.obs["policy"])
        same(info["final_obs"], result.obs["policy"])  # no episode ends in these steps
        same(reward, result.reward)
        same(terminated, result.terminated)
        same(truncated, result.truncated)


def test_a_time_limit_truncates_without_terminating_and_resets_in_the_same_step():
    envs = make_vec("go1-flat", 2, device="cpu", overrides=("episode_length_s=0.1",))  # 5 steps
    envs.reset(seed=0)
    zeros = torch.zeros(2, envs.single_action_space.shape[0])
    for _ in range(4):
        _, _, _, truncated, info = envs.step(zeros)
        assert not truncated.any() and not info["_final_obs"].any()
    obs, _, terminated, truncated, info = envs.step(zeros)
    assert truncated.all() and not terminated.any()
    assert (envs.env.episode_length == 0).all()  # the observation is the next episode's first
    torch.testing.assert_close(obs, envs.env.obs["policy"])
    # Its last is in info: the critic's (noise-free) final observation is what an env whose
    # episodes run longer observes after the same five steps from the same seed.
    assert info["_final_obs"].all() and info["_final_info"].all()
    assert info["_final_info"] is not info["_final_obs"]
    assert info["final_obs"].shape == obs.shape and not torch.equal(info["final_obs"], obs)
    longer = make_vec("go1-flat", 2, device="cpu")
    longer.reset(seed=0)
    for _ in range(5):
        expected = longer.step(zeros)[4]["critic"]
    torch.testing.assert_close(info["final_info"]["critic"], expected, rtol=0, atol=0)


def test_a_fall_and_a_faulted_world_have_final_observations_to_bootstrap_from():
    envs = make_vec("go1-flat", 3, device="cpu")
    envs.reset(seed=0)
    sim, zeros = envs.env.sim, torch.zeros(3, envs.single_action_space.shape[0])
    before = envs.env.obs["policy"].clone()
    sim.qpos[0, 3:7] = torch.tensor([0.0, 1.0, 0.0, 0.0])  # env 0 upside down: it falls this step
    sim.qvel[1, 0] = float("nan")  # env 1's state is not finite: a fault
    obs, _, terminated, truncated, info = envs.step(zeros)
    assert terminated.tolist() == [True, False, False] and truncated.tolist() == [False, True, False]
    assert info["_final_obs"].tolist() == [True, True, False]
    final, critic = info["final_obs"], info["final_info"]["critic"]
    gravity = next(s for s in envs.env.observations.layout["critic"] if s.name == "projected_gravity")
    assert critic[0, gravity.start + 2] > 0.9  # the fall's last observation: gravity points up
    torch.testing.assert_close(final[1], before[1])  # the fault's: the step's first, finite
    torch.testing.assert_close(final[2], obs[2])  # the others: what the step returned
    assert torch.isfinite(final).all() and torch.isfinite(critic).all()


def test_bad_input_is_named():
    with pytest.raises(UserInputError, match=r"^Unknown task 'go1-flatt'. Did you mean 'go1-flat'\?"):
        make_vec("go1-flatt", 2, device="cpu")
    with pytest.raises(
        UserInputError, match=r"^Unknown arrays 'jax'. Valid arrays are: \['torch', 'numpy'\]"
    ):
        make_vec("go1-flat", 2, device="cpu", arrays="jax")


def test_the_readmes_loop_runs():
    """README's CleanRL-style loop, on the CPU with 8 envs for 5 steps."""
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    (loop,) = [block for block in re.findall(r"```python\n(.*?)```", readme, re.S) if "make_vec" in block]
    small = loop.replace('"cuda"', '"cpu"').replace(".cuda()", "").replace("4096", "8").replace("10_000", "5")
    namespace: dict = {}
    exec(small, namespace)
    assert torch.isfinite(namespace["loss"]) and namespace["obs"].shape[0] == 8
