"""Observation terms by value, the height scan on a slope; groups: layout, scale, noise, history;
pushes; action delay in the env."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import torch

from locomotion.config import for_play, load_task
from locomotion.env import observations as terms
from locomotion.env.env import LocomotionEnv
from locomotion.env.observations import height_scan
from locomotion.terrain.heightmap import HeightMap

N = 4


def test_scaled_terms_in_layout_order_with_history():
    task = for_play(load_task("go1-flat", ("observations.policy.history=3",)))
    env = LocomotionEnv(task, N, device="cpu")
    layout = env.observations.layout["policy"]
    assert [s.name for s in layout] == [
        "base_lin_vel",
        "base_ang_vel",
        "projected_gravity",
        "velocity_commands",
        "joint_pos",
        "joint_vel",
        "last_action",
    ]
    frame = sum(s.size for s in layout)
    assert env.obs["policy"].shape == (N, 3 * frame)
    assert env.observations.dims()["policy"] == 3 * frame and isinstance(
        env.observations.dims()["policy"], int
    )
    env.step(torch.zeros(N, 12))
    actions = torch.full((N, 12), 0.5)
    obs = env.step(actions).obs["policy"].reshape(N, 3, frame)
    last = next(s for s in layout if s.name == "last_action")
    torch.testing.assert_close(obs[:, -1, last.start : last.start + last.size], actions)  # newest frame last
    assert (obs[:, -2, last.start : last.start + last.size] == 0).all()
    gyro = next(s for s in layout if s.name == "base_ang_vel")
    torch.testing.assert_close(obs[:, -1, gyro.start : gyro.start + 3], 0.25 * env.state.base_ang_vel)


def test_final_observations_are_the_next_ones_but_for_the_reset_and_leave_the_history_alone():
    task = for_play(load_task("go1-flat", ("observations.policy.history=2", "episode_length_s=0.06")))
    env = LocomotionEnv(task, N, device="cpu", final_observations=True)
    plain = LocomotionEnv(task, N, device="cpu")  # the same steps, without peeking
    actions = torch.full((N, 12), 0.3)
    for _ in range(2):
        result = env.step(actions)
        assert env.final_obs is not None
        torch.testing.assert_close(env.final_obs["policy"], result.obs["policy"], rtol=0, atol=0)
        torch.testing.assert_close(plain.step(actions).obs["policy"], result.obs["policy"], rtol=0, atol=0)
    result = env.step(actions)  # the third step ends every episode (3 policy steps of 0.02 s)
    assert result.truncated.all()
    frame = env.final_obs["policy"].shape[1] // 2
    final, first = env.final_obs["policy"].reshape(N, 2, frame), result.obs["policy"].reshape(N, 2, frame)
    torch.testing.assert_close(final[:, 0], plain.obs["policy"].reshape(N, 2, frame)[:, 1])  # its history
    torch.testing.assert_close(first[:, 0], first[:, 1])  # a new episode's history is its first frame
    assert not torch.equal(final, first)


def test_peeking_leaves_the_envs_random_stream_alone():
    task = load_task("go1-flat", ("episode_length_s=0.06",))  # noise, randomization and resets on
    peeking = LocomotionEnv(task, N, device="cpu", seed=4, final_observations=True)
    plain = LocomotionEnv(task, N, device="cpu", seed=4)
    generator = torch.Generator().manual_seed(0)
    for _ in range(5):
        actions = torch.randn(N, 12, generator=generator)
        peeked, result = peeking.step(actions), plain.step(actions)
        torch.testing.assert_close(peeked.obs["policy"], result.obs["policy"], rtol=0, atol=0)
        torch.testing.assert_close(peeked.reward, result.reward, rtol=0, atol=0)
    assert plain.final_obs is None and peeking.final_obs is not None


def test_pushes_kick_the_base_when_due():
    task = load_task(
        "go1-flat", ("randomization.push_interval_s=[0.02, 0.02]", "randomization.push_velocity=1.0")
    )
    env = LocomotionEnv(task, N, device="cpu")
    before = env.sim.qvel[:, :2].clone()
    env.randomizer.push(0.02)
    kick = env.sim.qvel[:, :2] - before
    assert (kick.abs() > 0).all() and (kick.abs() <= 1.0).all()


def test_action_delay_holds_targets_back():
    task = for_play(load_task("go1-flat", ("sim.action_delay=[2, 2]",)))
    env = LocomotionEnv(task, N, device="cpu")
    default = env.state.default_joint_pos
    targets = [env.targets(torch.full((N, 12), float(k))) for k in (1, 2, 3)]
    torch.testing.assert_close(targets[0], default.expand(N, -1))
    torch.testing.assert_close(targets[1], default.expand(N, -1))
    torch.testing.assert_close(targets[2], (default + env.sim.scene.robot.action_scale * 1.0).expand(N, -1))


def test_height_scan_points_turn_with_the_base_yaw_on_a_slope():
    # Ground h(x, y) = 0.5 x + 0.2 y, sampled every 0.1 m from (−1, −1): bilinear is exact on it.
    x, y = np.meshgrid(np.arange(31) * 0.1 - 1, np.arange(31) * 0.1 - 1)  # [row = y, col = x]
    ground = HeightMap(SimpleNamespace(heights=0.5 * x + 0.2 * y, origin=(-1.0, -1.0), resolution=0.1), "cpu")
    yaws = torch.tensor([0.0, math.pi / 2])
    zero = torch.zeros(2)
    state = SimpleNamespace(
        base_pos=torch.tensor([[0.0, 0.0, 1.0], [1.0, 0.5, 2.0]]),
        base_quat=torch.stack([torch.cos(yaws / 2), zero, zero, torch.sin(yaws / 2)], dim=1),
    )
    env = SimpleNamespace(state=state, device="cpu", ground_height=ground.sample)
    term = height_scan(env, size=(0.4, 0.2), resolution=0.2)
    # Points p (forward, left) = (−0.2, −0.1), (−0.2, 0.1), (0, −0.1), (0, 0.1), (0.2, −0.1), (0.2, 0.1).
    # Env 0 faces +x: world = p, scan = 1 − h(p): e.g. (0.2, −0.1) → 1 − (0.1 − 0.02) = 0.92.
    # Env 1 faces +y: world = (1, 0.5) + (−p_y, p_x), scan = 2 − h: e.g. (0.2, −0.1) → (1.1, 0.7),
    # h = 0.55 + 0.14 = 0.69, scan 1.31 (a frame turned the other way would give (0.9, 0.3): 1.49).
    expected = torch.tensor([[1.12, 1.08, 1.02, 0.98, 0.92, 0.88], [1.39, 1.49, 1.35, 1.45, 1.31, 1.41]])
    torch.testing.assert_close(term(env), expected)
    assert height_scan(env)(env).shape == (2, 17 * 11)  # by default 1.6 m × 1.0 m every 0.1 m
    # base_height samples the same ground under the base: 1 − h(0, 0) and 2 − h(1, 0.5) = 2 − 0.6.
    torch.testing.assert_close(terms.base_height(env), torch.tensor([[1.0], [1.4]]))


def test_observation_terms_by_value():
    state = SimpleNamespace(
        base_lin_vel=torch.tensor([[1.0, 2.0, 3.0]]),
        base_ang_vel=torch.tensor([[4.0, 5.0, 6.0]]),
        projected_gravity=torch.tensor([[0.0, 0.6, -0.8]]),
        joint_pos=torch.tensor([[0.5, -0.5]]),
        default_joint_pos=torch.tensor([0.1, -0.2]),
        joint_vel=torch.tensor([[7.0, 8.0]]),
        foot_contact=torch.tensor([[True, False, True]]),
        base_pos=torch.tensor([[1.0, 2.0, 0.45]]),
    )
    env = SimpleNamespace(
        state=state,
        commands=SimpleNamespace(value=torch.tensor([[0.5, 0.0, -0.5]])),
        actions=torch.tensor([[0.25, -0.75]]),
        ground_height=lambda xy: torch.full(xy.shape[:-1], 0.1),
    )
    assert terms.base_lin_vel(env).tolist() == [[1.0, 2.0, 3.0]]
    assert terms.base_ang_vel(env).tolist() == [[4.0, 5.0, 6.0]]
    torch.testing.assert_close(terms.projected_gravity(env), torch.tensor([[0.0, 0.6, -0.8]]))
    assert terms.velocity_commands(env).tolist() == [[0.5, 0.0, -0.5]]
    torch.testing.assert_close(terms.joint_pos(env), torch.tensor([[0.4, -0.3]]))  # from the default pose
    assert terms.joint_vel(env).tolist() == [[7.0, 8.0]]
    assert terms.last_action(env).tolist() == [[0.25, -0.75]]
    assert terms.foot_contact(env).tolist() == [[1.0, 0.0, 1.0]]
    torch.testing.assert_close(terms.base_height(env), torch.tensor([[0.35]]))  # above the ground under it
