"""The managers against hand-computed values on crafted states: the weighted reward with its dt and
its clip at zero, the episode sums, the observation noise, scale and clip, and the terminations."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace
from typing import Annotated

import pytest
import torch

from locomotion.config import (
    ObsGroupConfig,
    ObsTermConfig,
    RewardTermConfig,
    TerminationTermConfig,
    load_task,
)
from locomotion.env.managers import (
    EpisodeLog,
    ObservationManager,
    RewardManager,
    TerminationManager,
    _check_output,
)
from locomotion.env.terminations import TERMINATIONS
from locomotion.env.terms import check_terms
from locomotion.errors import UserInputError
from locomotion.ranges import NON_NEGATIVE


def crafted(n: int = 2, **state) -> SimpleNamespace:
    """An env with n envs, a policy step of 0.02 s and just the state the terms below read."""
    defaults = {
        "base_lin_vel": torch.zeros(n, 3),
        "base_ang_vel": torch.zeros(n, 3),
        "fall_contact": torch.zeros(n, 2, dtype=torch.bool),
        "base_quat": torch.tensor([[1.0, 0.0, 0.0, 0.0]] * n),
    }
    commands = state.pop("commands", torch.zeros(n, 3))
    return SimpleNamespace(
        state=SimpleNamespace(**(defaults | state)),
        commands=SimpleNamespace(value=commands),
        step_dt=0.02,
        num_envs=n,
        device="cpu",
    )


# Env 0 rises at 0.3 m/s, env 1 at 2 m/s: lin_vel_z = v_z² = 0.09 and 4.0.
RISING = torch.tensor([[0.0, 0.0, 0.3], [0.0, 0.0, 2.0]])
TERMS = {"alive": RewardTermConfig(weight=2.0), "lin_vel_z": RewardTermConfig(weight=-1.0)}


def test_reward_is_the_weighted_sum_times_dt():
    env = crafted(base_lin_vel=RISING)
    manager = RewardManager(TERMS, env, only_positive=False)
    reward = manager.compute(env, valid=torch.ones(2, dtype=torch.bool))
    # r = Σ w f dt: alive 2 · 1 · 0.02 = 0.04; lin_vel_z −1 · (0.09, 4.0) · 0.02 = (−0.0018, −0.08)
    torch.testing.assert_close(manager.last, torch.tensor([[0.04, -0.0018], [0.04, -0.08]]))
    torch.testing.assert_close(reward, torch.tensor([0.0382, -0.04]))


def test_only_positive_rewards_clip_the_total_at_zero_not_the_terms():
    env = crafted(base_lin_vel=RISING)
    manager = RewardManager(TERMS, env, only_positive=True)
    reward = manager.compute(env, valid=torch.ones(2, dtype=torch.bool))
    # (0.0382, −0.04) → (0.0382, 0); the terms and their sums keep their signs for the logs
    torch.testing.assert_close(reward, torch.tensor([0.0382, 0.0]))
    torch.testing.assert_close(manager.episode_sums, torch.tensor([[0.04, -0.0018], [0.04, -0.08]]))


def test_episode_sums_add_up_close_and_skip_faulted_worlds():
    env = crafted(base_lin_vel=RISING)
    manager = RewardManager(TERMS, env, only_positive=True)
    everyone = torch.ones(2, dtype=torch.bool)
    for _ in range(3):
        manager.compute(env, valid=everyone)
    # A faulted env 1 gets 0 and adds nothing to its sums.
    reward = manager.compute(env, valid=torch.tensor([True, False]))
    torch.testing.assert_close(reward, torch.tensor([0.0382, 0.0]))
    assert (manager.last[1] == 0).all()
    # After 4 steps env 0 holds 4 × (0.04, −0.0018); env 1 after 3: 3 × (0.04, −0.08).
    closed = manager.reset(torch.tensor([False, True]))
    torch.testing.assert_close(closed, torch.tensor([0.12, -0.24]))
    torch.testing.assert_close(manager.episode_sums, torch.tensor([[0.16, -0.0072], [0.0, 0.0]]))


def test_a_reset_restarts_the_stateful_terms_of_the_reset_envs_only():
    # feet_air_time keeps each foot's time in the air: 3 steps up, then env 1 is reset, then both land.
    env = crafted(
        foot_contact=torch.zeros(2, 1, dtype=torch.bool), commands=torch.tensor([[1.0, 0.0, 0.0]] * 2)
    )
    manager = RewardManager(
        {"feet_air_time": RewardTermConfig(1.0, {"threshold": 0.0})}, env, only_positive=False
    )
    for _ in range(3):
        manager.compute(env, valid=torch.ones(2, dtype=torch.bool))
    manager.reset(torch.tensor([False, True]))
    env.state.foot_contact = torch.ones(2, 1, dtype=torch.bool)
    reward = manager.compute(env, valid=torch.ones(2, dtype=torch.bool))
    # env 0 lands after 4 steps in the air: 1 · 0.08 s · dt 0.02; env 1 starts standing, so no landing
    torch.testing.assert_close(reward, torch.tensor([0.0016, 0.0]))


def _observations(term: ObsTermConfig, env: SimpleNamespace, noise: bool = True) -> ObservationManager:
    group = ObsGroupConfig(terms={"velocity_commands": term}, noise=noise)
    return ObservationManager({"policy": group}, env, torch.Generator().manual_seed(0))


def test_observations_are_scaled_then_clipped():
    env = crafted(commands=torch.tensor([[0.5, 1.0, -3.0], [0.1, -0.7, 0.0]]))
    obs = _observations(ObsTermConfig(scale=2.0, clip=1.5), env).compute(env)
    assert obs.batch_size == torch.Size([2])  # one row per env, as the learners' storage expects
    # 2 · (0.5, 1.0, −3.0) = (1.0, 2.0, −6.0), clipped to ±1.5; 2 · (0.1, −0.7, 0) = (0.2, −1.4, 0)
    torch.testing.assert_close(obs["policy"], torch.tensor([[1.0, 1.5, -1.5], [0.2, -1.4, 0.0]]))


def test_observation_noise_is_uniform_in_plus_minus_noise_before_the_scale():
    n = 2000
    env = crafted(n, commands=torch.zeros(n, 3))
    manager = _observations(ObsTermConfig(scale=0.25, noise=0.2), env)
    # obs = 0.25 (0 + u), u ~ U(−0.2, 0.2): within ±0.05, mean 0, std 0.05/√3 = 0.0289
    obs = manager.compute(env)["policy"]
    assert obs.abs().max() <= 0.05 + 1e-7
    assert obs.abs().max() > 0.0499  # 6000 draws reach the ends of the range
    assert abs(obs.mean().item()) < 0.002
    assert obs.std().item() == pytest.approx(0.05 / 3**0.5, rel=0.03)
    # Each draw is new: two observations of the same state differ everywhere.
    assert (manager.compute(env)["policy"] != obs).all()
    # With the group's noise off the same term is exact.
    assert (
        _observations(ObsTermConfig(scale=0.25, noise=0.2), env, noise=False).compute(env)["policy"] == 0
    ).all()


def test_terminations_or_their_terms_and_remember_which_fired():
    env = crafted(3, fall_contact=torch.tensor([[False, True], [False, False], [False, False]]))
    tilted = torch.tensor([0.0, 1.2, 0.0])  # rad about x; bad_orientation's limit is 1.0
    env.state.base_quat = torch.stack(
        [torch.cos(tilted / 2), torch.sin(tilted / 2), torch.zeros(3), torch.zeros(3)], dim=1
    )
    terms = {
        "fall_contact": TerminationTermConfig(),
        "bad_orientation": TerminationTermConfig({"limit": 1.0}),
    }
    manager = TerminationManager(terms, env)
    assert manager.compute(env).tolist() == [True, True, False]
    assert manager.last.tolist() == [[True, False], [False, True], [False, False]]
    # Closing envs 0 and 2 counts env 0's fall once; env 1's stays until its episode closes.
    assert manager.reset(torch.tensor([True, False, True])).tolist() == [1, 0]
    assert manager.last.tolist() == [[False, False], [False, True], [False, False]]


class StepsOver:
    """A stateful termination term for the test below: fires once an env has run `limit` steps; it
    is built with the env and counts steps per env."""

    def __init__(self, env, *, limit: Annotated[int, NON_NEGATIVE]):
        self.steps = torch.zeros(env.num_envs, dtype=torch.long, device=env.device)
        self.limit = limit

    def __call__(self, env):
        self.steps += 1
        return self.steps > self.limit

    def reset(self, mask):
        self.steps.masked_fill_(mask, 0)


def test_stateful_termination_terms_are_built_with_the_env_and_reset_for_the_reset_envs(monkeypatch):
    monkeypatch.setitem(TERMINATIONS._terms, "steps_over", StepsOver)
    env = crafted(2)
    manager = TerminationManager({"steps_over": TerminationTermConfig({"limit": 2})}, env)
    for _ in range(2):
        assert manager.compute(env).tolist() == [False, False]
    manager.reset(torch.tensor([False, True]))  # env 1 starts counting again
    assert manager.compute(env).tolist() == [True, False]


def test_a_term_of_the_wrong_type_or_size_is_named_on_its_first_call():
    env = crafted(base_lin_vel=RISING.double())  # lin_vel_z returns float64
    manager = RewardManager(TERMS, env, only_positive=False)
    with pytest.raises(
        TypeError,
        match=r"^Reward term 'lin_vel_z' must return a 1-D torch.float32 tensor, "
        r"got torch.float64 of shape \(2,\)$",
    ):
        manager.compute(env, valid=torch.ones(2, dtype=torch.bool))
    env = crafted(3, base_lin_vel=RISING)  # 2 rows of state for 3 envs
    with pytest.raises(TypeError, match=r"Reward term 'lin_vel_z' returned 2 rows for 3 envs"):
        RewardManager(TERMS, env, only_positive=False).compute(env, valid=torch.ones(3, dtype=torch.bool))
    env = crafted(commands=torch.zeros(2, 3, dtype=torch.float64))
    with pytest.raises(
        TypeError, match=r"Observation term 'velocity_commands' must return a 2-D torch.float32"
    ):
        _observations(ObsTermConfig(), env)
    with pytest.raises(
        TypeError, match=r"^Reward term 'x' must return a 1-D torch.float32 tensor, got <class 'float'>$"
    ):
        _check_output("x", "Reward", 1.0, 2, torch.float32, 1)


def test_no_termination_terms_never_terminate():
    env = crafted(3)
    terminated = TerminationManager({}, env).compute(env)
    assert terminated.dtype == torch.bool and terminated.tolist() == [False, False, False]


def test_a_termination_term_of_the_wrong_size_is_named_on_its_first_call():
    env = crafted(3, fall_contact=torch.zeros(2, 2, dtype=torch.bool))  # 2 rows of state for 3 envs
    manager = TerminationManager({"fall_contact": TerminationTermConfig()}, env)
    with pytest.raises(TypeError, match=r"^Termination term 'fall_contact' returned 2 rows for 3 envs$"):
        manager.compute(env)


def test_the_episode_log_reads_means_over_the_episodes_ended_since_the_last_read():
    log = EpisodeLog(["Episode_Reward/a", "Episode_Termination/b"], "cpu")
    log.add(torch.tensor([3.0, 1.0]), torch.tensor(2.0))  # two episodes ended, one by b
    log.add(torch.tensor([1.0, 0.0]), torch.tensor(2.0))
    assert log.read() == {"Episode_Reward/a": 1.0, "Episode_Termination/b": 0.25}
    assert log.read() == {}  # none since


def test_unknown_terms_and_parameters_are_named_before_an_env_is_built():
    task = load_task("go1-flat")
    typo = dataclasses.replace(task, rewards={**task.rewards, "lin_vel_zz": RewardTermConfig(weight=-1.0)})
    with pytest.raises(UserInputError, match=r"Unknown reward term 'lin_vel_zz'. Did you mean 'lin_vel_z'\?"):
        check_terms(typo)
    bad = dataclasses.replace(task, terminations={"bad_orientation": TerminationTermConfig({"limt": 1.0})})
    with pytest.raises(UserInputError, match=r"Unknown parameter 'terminations.bad_orientation.limt'"):
        check_terms(bad)
    bad = dataclasses.replace(task, rewards={"track_lin_vel_xy": RewardTermConfig(1.0, {"sigma": 0.5})})
    with pytest.raises(UserInputError, match=r"Unknown parameter 'rewards.track_lin_vel_xy.sigma'"):
        check_terms(bad)
    group = dataclasses.replace(
        task.observations["policy"], terms={"height_scan": ObsTermConfig(params={"sizes": [1.0, 1.0]})}
    )
    with pytest.raises(
        UserInputError, match=r"Unknown parameter 'observations.policy.terms.height_scan.sizes'"
    ):
        check_terms(dataclasses.replace(task, observations={"policy": group}))
    group = dataclasses.replace(task.observations["policy"], terms={"height_scn": ObsTermConfig()})
    with pytest.raises(UserInputError, match=r"Unknown observation term 'height_scn'"):
        check_terms(dataclasses.replace(task, observations={"policy": group}))


def test_the_managers_name_a_bad_parameter_with_its_place_too():
    # An env built without check_terms (eval, the viewer) gets the same message from its managers.
    env = crafted()
    with pytest.raises(UserInputError, match=r"Unknown parameter 'rewards.lin_vel_z.sigma'"):
        RewardManager({"lin_vel_z": RewardTermConfig(1.0, {"sigma": 0.5})}, env, only_positive=False)
    with pytest.raises(UserInputError, match=r"Unknown parameter 'terminations.bad_orientation.limt'"):
        TerminationManager({"bad_orientation": TerminationTermConfig({"limt": 1.0})}, env)
    with pytest.raises(
        UserInputError, match=r"Unknown parameter 'observations.policy.terms.velocity_commands.s'"
    ):
        _observations(ObsTermConfig(params={"s": 1.0}), env)
