"""Reward terms against hand-computed values on crafted states."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest
import torch

from locomotion.checked_dataclasses import check_params
from locomotion.env import rewards
from locomotion.errors import UserInputError


def crafted(**state) -> SimpleNamespace:
    """An env holding just what the terms read: two envs, policy step 0.02 s."""
    defaults = {
        "base_lin_vel": torch.zeros(2, 3),
        "base_ang_vel": torch.zeros(2, 3),
        "projected_gravity": torch.tensor([[0.0, 0.0, -1.0]] * 2),
        "joint_pos": torch.zeros(2, 2),
        "default_joint_pos": torch.zeros(2),
        "joint_limits": torch.tensor([[-1.0, 1.0], [0.0, 2.0]]),
        "joint_torque": torch.zeros(2, 2),
        "joint_acc": torch.zeros(2, 2),
        "foot_contact": torch.zeros(2, 2, dtype=torch.bool),
        "sensors": {"foot_vel": torch.zeros(2, 2, 3)},
        "undesired_contact": torch.zeros(2, 3, dtype=torch.bool),
        "base_pos": torch.zeros(2, 3),
    }
    commands = state.pop("commands", torch.zeros(2, 3))
    env = SimpleNamespace(
        state=SimpleNamespace(**(defaults | state)),
        commands=SimpleNamespace(value=commands),
        actions=state.pop("actions", torch.zeros(2, 2)),
        last_actions=torch.zeros(2, 2),
        step_dt=0.02,
        num_envs=2,
        device="cpu",
        terminated=torch.tensor([True, False]),
    )
    env.ground_height = lambda xy: torch.zeros(len(xy))
    return env


def test_lin_vel_tracking_is_an_exp_kernel():
    env = crafted(
        commands=torch.tensor([[1.0, 0.0, 0.0], [0.5, 0.5, 0.0]]),
        base_lin_vel=torch.tensor([[0.5, 0.2, 9.0], [0.5, 0.5, 0.0]]),
    )
    # exp(−(0.5² + 0.2²) / 0.5²) = exp(−1.16); the z velocity does not count
    expected = torch.tensor([math.exp(-1.16), 1.0])
    torch.testing.assert_close(rewards.track_lin_vel_xy(env, std=0.5), expected)


def test_yaw_rate_tracking():
    env = crafted(
        commands=torch.tensor([[0, 0, 1.0], [0, 0, -1.0]]),
        base_ang_vel=torch.tensor([[3, 3, 0.5], [0, 0, -1.0]]),
    )
    torch.testing.assert_close(rewards.track_ang_vel_z(env, std=0.5), torch.tensor([math.exp(-1.0), 1.0]))


def test_penalties_are_squared_norms():
    env = crafted(
        base_lin_vel=torch.tensor([[0.0, 0.0, 0.3], [0.0, 0.0, -2.0]]),
        base_ang_vel=torch.tensor([[1.0, 2.0, 7.0], [0.0, 0.5, 0.0]]),
        projected_gravity=torch.tensor([[0.0, -math.sin(0.3), -math.cos(0.3)], [0.0, 0.0, -1.0]]),
        joint_torque=torch.tensor([[3.0, 4.0], [0.0, 1.0]]),
        joint_acc=torch.tensor([[100.0, 0.0], [10.0, 10.0]]),
        actions=torch.tensor([[1.0, -1.0], [0.5, 0.0]]),
    )
    torch.testing.assert_close(rewards.lin_vel_z(env), torch.tensor([0.09, 4.0]))
    torch.testing.assert_close(rewards.ang_vel_xy(env), torch.tensor([5.0, 0.25]))
    torch.testing.assert_close(rewards.flat_orientation(env), torch.tensor([math.sin(0.3) ** 2, 0.0]))
    torch.testing.assert_close(rewards.joint_torques(env), torch.tensor([25.0, 1.0]))
    torch.testing.assert_close(rewards.joint_acc(env), torch.tensor([10000.0, 200.0]))
    torch.testing.assert_close(rewards.action_rate(env), torch.tensor([2.0, 0.25]))


def test_the_safety_correction_is_the_squared_distance_the_filter_moved_the_targets():
    env = crafted()
    env.safety = SimpleNamespace(correction=torch.tensor([[0.1, -0.3], [0.0, 0.0]]))
    torch.testing.assert_close(rewards.safety_correction(env), torch.tensor([0.1, 0.0]))
    env.safety = None  # the filter off: nothing moved
    torch.testing.assert_close(rewards.safety_correction(env), torch.zeros(2))


def test_joint_limit_penalty_counts_distance_past_the_soft_limits():
    # Ranges [-1, 1] and [0, 2]; at soft_ratio 0.9 the soft limits are [-0.9, 0.9] and [0.1, 1.9].
    env = crafted(joint_pos=torch.tensor([[0.95, 0.0], [0.0, 1.0]]))
    torch.testing.assert_close(rewards.joint_pos_limits(env, soft_ratio=0.9), torch.tensor([0.05 + 0.1, 0.0]))


def test_contact_slip_height_and_standing_terms():
    env = crafted(
        undesired_contact=torch.tensor([[True, False, True], [False, False, False]]),
        foot_contact=torch.tensor([[True, False], [True, True]]),
        sensors={
            "foot_vel": torch.tensor([[[0.3, 0.4, 9.0], [5.0, 5.0, 0.0]], [[0.1, 0.0, 0.0], [0.0, 0.2, 0.0]]])
        },
        base_pos=torch.tensor([[0.0, 0.0, 0.25], [0.0, 0.0, 0.30]]),
        joint_pos=torch.tensor([[0.1, -0.2], [0.1, -0.2]]),
        commands=torch.tensor([[0.0, 0.05, 0.0], [1.0, 0.0, 0.0]]),
    )
    torch.testing.assert_close(rewards.undesired_contacts(env), torch.tensor([2.0, 0.0]))
    # only feet in contact slip: 0.3² + 0.4² = 0.25; 0.1² + 0.2² = 0.05
    torch.testing.assert_close(rewards.feet_slip(env), torch.tensor([0.25, 0.05]))
    torch.testing.assert_close(rewards.base_height(env, target=0.3), torch.tensor([0.0025, 0.0]))
    # |0.1| + |−0.2| while the command is below 0.1; nothing while moving
    torch.testing.assert_close(rewards.stand_still(env, command_threshold=0.1), torch.tensor([0.3, 0.0]))
    torch.testing.assert_close(rewards.termination(env), torch.tensor([1.0, 0.0]))
    torch.testing.assert_close(rewards.alive(env), torch.tensor([1.0, 1.0]))


def test_feet_air_time_rewards_landings_after_long_swings_only_while_moving():
    env = crafted(commands=torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    term = rewards.feet_air_time(env, threshold=0.1)
    # Foot 0 of both envs leaves the ground for 10 steps (0.2 s) and lands; foot 1 stays down.
    contact = torch.tensor([[False, True], [False, True]])
    for _ in range(10):
        env.state.foot_contact = contact
        assert (term(env) == 0).all()
    env.state.foot_contact = torch.ones(2, 2, dtype=torch.bool)
    # Landing after 0.2 s in the air, the 11th step counted: 0.22 − 0.1 = 0.12; env 1 is told to stand.
    torch.testing.assert_close(term(env), torch.tensor([0.12, 0.0]))
    assert (term(env) == 0).all()  # no second landing


def test_term_parameters_are_checked_against_the_signature():
    assert check_params(rewards.track_lin_vel_xy, {"std": 1}, "rewards.x") == {"std": 1.0}
    with pytest.raises(UserInputError, match=r"Unknown parameter 'rewards.x.sigma'.*'rewards.x.std'"):
        check_params(rewards.track_lin_vel_xy, {"sigma": 1.0}, "rewards.x")
    with pytest.raises(UserInputError, match=r"rewards.h.target: expected a number, got 'high'"):
        check_params(rewards.base_height, {"target": "high"}, "rewards.h")
    with pytest.raises(UserInputError, match=r"Missing parameter rewards.h.target"):
        check_params(rewards.base_height, {}, "rewards.h")


def test_defaults_are_the_documented_ones():
    env = crafted(
        commands=torch.tensor([[1.0, 0.0, 1.0], [0.0, 0.0, 0.0]]),
        base_lin_vel=torch.tensor([[0.5, 0.0, 0.0], [0.0, 0.0, 0.0]]),
        base_ang_vel=torch.tensor([[0.0, 0.0, 0.5], [0.0, 0.0, 0.0]]),
        joint_pos=torch.tensor([[0.95, 0.0], [0.0, 1.0]]),
    )
    # σ = 0.5: exp(−0.5² / 0.5²) = exp(−1)
    torch.testing.assert_close(rewards.track_lin_vel_xy(env), torch.tensor([math.exp(-1.0), 1.0]))
    torch.testing.assert_close(rewards.track_ang_vel_z(env), torch.tensor([math.exp(-1.0), 1.0]))
    # soft_ratio 0.9: env 0's joints are 0.05 past 0.9 and 0.1 below 0.1
    torch.testing.assert_close(rewards.joint_pos_limits(env), torch.tensor([0.15, 0.0]))
    # command_threshold 0.1: env 1 (command 0) stands still, env 0 does not
    torch.testing.assert_close(rewards.stand_still(env), torch.tensor([0.0, 1.0]))
    slow = crafted(commands=torch.tensor([[0.3, 0.0, 0.0], [0.05, 0.0, 0.0]]), joint_pos=torch.ones(2, 2))
    torch.testing.assert_close(rewards.stand_still(slow), torch.tensor([0.0, 2.0]))  # 0.3 m/s moves


def test_height_and_standing_terms_measure_from_the_ground_and_the_default_pose():
    env = crafted(
        base_pos=torch.tensor([[0.0, 0.0, 0.45], [0.0, 0.0, 0.3]]),
        joint_pos=torch.tensor([[0.2, -0.3], [0.2, -0.3]]),
        default_joint_pos=torch.tensor([0.1, -0.1]),
        # env 1's command is exactly at the threshold: not (near) zero
        commands=torch.tensor([[0.0, 0.0, 0.05], [0.1, 0.0, 0.0]]),
    )
    env.ground_height = lambda xy: torch.full((len(xy),), 0.1)
    # (0.45 − 0.1 − 0.3)² = 0.0025; (0.3 − 0.1 − 0.3)² = 0.01
    torch.testing.assert_close(rewards.base_height(env, target=0.3), torch.tensor([0.0025, 0.01]))
    # |0.2 − 0.1| + |−0.3 + 0.1| = 0.3 for env 0; env 1 is commanded to move
    torch.testing.assert_close(rewards.stand_still(env, command_threshold=0.1), torch.tensor([0.3, 0.0]))


def test_joint_deviation_sums_the_selected_joints_distance_from_the_default_pose():
    env = crafted(
        joint_pos=torch.tensor([[0.2, -0.3], [0.1, 0.5]]), default_joint_pos=torch.tensor([0.1, -0.1])
    )
    env.sim = SimpleNamespace(scene=SimpleNamespace(joints=SimpleNamespace(names=("hip", "knee"))))
    knee = rewards.joint_deviation(env, joints="kn.*")
    torch.testing.assert_close(knee(env), torch.tensor([0.2, 0.6]))  # |−0.3 + 0.1|, |0.5 + 0.1|
    every = rewards.joint_deviation(env)  # all joints by default
    torch.testing.assert_close(every(env), torch.tensor([0.3, 0.6]))
    with pytest.raises(
        UserInputError, match=r"joint_deviation: 'ankle' matches no joint; joints are \['hip', 'knee'\]"
    ):
        rewards.joint_deviation(env, joints="ankle")


def test_feet_air_time_starts_each_swing_and_episode_from_zero():
    env = crafted(commands=torch.tensor([[1.0, 0.0, 0.0], [0.1, 0.0, 0.0]]))
    term = rewards.feet_air_time(env)  # threshold 0.4 s, command threshold 0.1

    def swing(steps: int) -> torch.Tensor:
        """Foot 0 of both envs in the air for `steps` steps, then down: the reward of the landing."""
        for _ in range(steps):
            env.state.foot_contact = torch.tensor([[False, True], [False, True]])
            assert (term(env) == 0).all()
        env.state.foot_contact = torch.ones(2, 2, dtype=torch.bool)
        return term(env)

    # 24 steps in the air and the landing's: 0.5 − 0.4 = 0.1; env 1's command is at the threshold: 0
    torch.testing.assert_close(swing(24), torch.tensor([0.1, 0.0]))
    torch.testing.assert_close(swing(29), torch.tensor([0.2, 0.0]))  # the second swing counts alone
    term.reset(torch.tensor([True, False]))
    torch.testing.assert_close(swing(24), torch.tensor([0.1, 0.0]))  # so does a new episode's first


def test_tracking_width_and_action_rate_on_values_where_the_forms_differ():
    env = crafted(
        commands=torch.tensor([[1.0, 0.0, 1.0], [0.0, 0.0, 0.0]]),
        base_lin_vel=torch.tensor([[0.75, 0.0, 0.0], [0.0, 0.0, 0.0]]),
        base_ang_vel=torch.tensor([[0.0, 0.0, 0.75], [0.0, 0.0, 0.0]]),
    )
    # σ = 0.25: exp(−0.25² / 0.25²) = exp(−1); at σ = 0.5, e / σ² = e / σ · 2 could not tell them apart
    torch.testing.assert_close(rewards.track_lin_vel_xy(env, std=0.25), torch.tensor([math.exp(-1.0), 1.0]))
    torch.testing.assert_close(rewards.track_ang_vel_z(env, std=0.25), torch.tensor([math.exp(-1.0), 1.0]))
    env.actions = torch.tensor([[1.0, -1.0], [0.5, 0.5]])
    env.last_actions = torch.tensor([[0.5, -0.5], [0.5, 0.0]])
    torch.testing.assert_close(rewards.action_rate(env), torch.tensor([0.5, 0.25]))  # 0.5² + 0.5², 0.5²
