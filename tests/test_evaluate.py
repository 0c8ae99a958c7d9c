"""The eval metrics on hand-made steps: the tracking errors' equations, and no error (a dash in the
table) where no step was measured; the checks of an eval request in the Python entry points."""

from __future__ import annotations

import json
import math
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch

from locomotion.config import eval_num_envs, load_task
from locomotion.deploy import format_table
from locomotion.env.env import LocomotionEnv
from locomotion.errors import UserInputError
from locomotion.evaluate import (
    RewardRates,
    TrackingMetrics,
    eval_env,
    format_held_out,
    json_text,
    terrain_matrix,
)


def _env(lin_vel, ang_vel, command):
    n = len(lin_vel)
    state = SimpleNamespace(
        base_pos=torch.zeros(n, 3),
        base_lin_vel=torch.tensor(lin_vel),
        base_ang_vel=torch.tensor(ang_vel),
    )
    return SimpleNamespace(
        num_envs=n,
        device="cpu",
        state=state,
        commands=SimpleNamespace(value=torch.tensor(command)),
        step_dt=0.02,
    )


def _step(metrics, terminated):
    metrics.add(SimpleNamespace(terminated=torch.tensor(terminated)))


def test_errors_follow_their_equations_after_the_warm_up():
    # command (1, 0, 0.5), velocity (0.6, 0.3, ·, ω_z = 0): ‖(0.4, −0.3)‖ = 0.5 m/s, |0.5 − 0| = 0.5 rad/s
    env = _env([[0.6, 0.3, 0.0]], [[0.0, 0.0, 0.0]], [[1.0, 0.0, 0.5]])
    metrics = TrackingMetrics(env, warmup_steps=1)
    _step(metrics, [False])  # the warm-up step: not counted
    env.state.base_lin_vel[:] = torch.tensor([0.6, 0.3, 0.0])
    _step(metrics, [False])
    env.state.base_lin_vel[:] = torch.tensor([1.0, 0.0, 0.0])  # perfect tracking of vx, vy
    _step(metrics, [False])
    summary = metrics.summary()
    assert math.isclose(summary["lin_vel_error"], 0.25, abs_tol=1e-6)  # (0.5 + 0) / 2 counted steps
    assert math.isclose(summary["yaw_rate_error"], 0.5, abs_tol=1e-6)
    assert summary["fall_rate"] == 0.0


def test_the_step_a_robot_falls_in_counts_for_its_rewards_not_its_tracking():
    env = _env([[0.0, 0.0, 0.0]] * 2, [[0.0, 0.0, 0.0]] * 2, [[1.0, 0.0, 0.0]] * 2)
    metrics = TrackingMetrics(env, warmup_steps=1)
    _step(metrics, [False, False])  # the warm-up
    assert metrics.stepped.tolist() == [False, False]
    _step(metrics, [True, False])  # robot 0 falls: its termination penalty is this step's reward
    assert metrics.stepped.tolist() == [True, True] and metrics.counted.tolist() == [False, True]
    _step(metrics, [False, False])
    assert metrics.stepped.tolist() == [False, True]  # fallen: nothing more counts


def test_no_error_is_reported_when_every_robot_fell_in_the_warm_up():
    env = _env([[0.0, 0.0, 0.0]] * 2, [[0.0, 0.0, 0.0]] * 2, [[1.0, 0.0, 0.0]] * 2)
    metrics = TrackingMetrics(env, warmup_steps=5)
    _step(metrics, [True, True])
    summary = metrics.summary()
    assert math.isnan(summary["lin_vel_error"]) and math.isnan(summary["yaw_rate_error"])
    assert summary["fall_rate"] == 1.0
    assert json.loads(json_text({"overall": summary}))["overall"]["lin_vel_error"] is None
    assert format_table("eval", [("all", summary)]).splitlines()[-1].split()[:4] == [
        "all",
        "-",
        "-",
        "100.0%",
    ]
    held_out = {"terrain": "stairs_up:step_height=0.18", "success_rate": 0.0, "distance_m": 0.0} | summary
    assert (
        format_held_out(load_task("go1-rough"), Path("m.pt"), [held_out]).splitlines()[-1].split()[-1] == "-"
    )


def test_the_python_entry_points_check_the_eval_request_too():
    task = load_task("go1-flat")
    with pytest.raises(UserInputError, match="Task 'go1-flat' has no terrain grid"):
        terrain_matrix(task, Path("unread.pt"), None, "cpu")
    with pytest.raises(UserInputError, match="--num-envs 8 is fewer than the 9 eval commands"):
        eval_env(task, 8, "cpu")
    assert eval_num_envs(task, 9) == 9  # one env per command is enough
    assert eval_num_envs(task, None) == 9 * 16


def test_the_reward_rates_sum_to_the_rewards_of_the_counted_steps():
    # only_positive_rewards off, so that the step's reward is the sum of its terms
    env = LocomotionEnv(load_task("go1-flat", ("only_positive_rewards=false",)), 4, device="cpu", seed=0)
    metrics, rates = TrackingMetrics(env, warmup_steps=2), RewardRates(env)
    total = torch.zeros(4)
    generator = torch.Generator().manual_seed(0)
    for _ in range(8):
        result = env.step(torch.randn(4, env.num_actions, generator=generator))
        metrics.add(result)
        rates.add(metrics.stepped)
        total += result.reward * metrics.stepped
    envs = torch.tensor([True, True, False, True])
    summary = rates.summary(envs)
    assert list(summary) == env.rewards.names
    # Σ_i (rate_i · counted seconds) = Σ over the counted steps of r = Σ_i w_i f_i dt
    seconds = float(rates.steps[envs].sum()) * env.step_dt
    assert seconds > 0 and math.isclose(
        sum(summary.values()) * seconds, float(total[envs].sum()), rel_tol=1e-5
    )
    assert summary["track_lin_vel_xy"] > 0 and summary["joint_torques"] < 0  # weights included
