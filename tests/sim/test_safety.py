"""The safety filter on PD targets: its equations against hand-computed values, a safe target is never
changed, and under uniform random actions in the real simulator no joint leaves its range."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest
import torch

from locomotion.config import load_task
from locomotion.deploy import Safety, safe_intervals, safe_target, settles_within
from locomotion.env.env import LocomotionEnv
from locomotion.errors import UserInputError

T = 0.02  # policy period, s
SAFETY = Safety(enabled=True, position_alpha=0.5, velocity_alpha=0.5, braking_time=0.06, one_way_coast=True)
# one joint's limits: q in [−1, 1] rad, |q̇| <= 10 rad/s, |τ| <= 10 N·m; kp = 20, kd = 1
LIMITS = (np.array([-1.0]), np.array([1.0]), np.array([10.0]), np.array([10.0]))
KP, KD = np.array([20.0]), np.array([1.0])


NO_VELOCITY_LIMIT = (LIMITS[0], LIMITS[1], np.array([np.inf]), LIMITS[3])


def _safe(
    target: float,
    q: float,
    qd: float,
    previous: float | None = None,
    safety=SAFETY,
    limits=LIMITS,
    settles: float = 0.0,
) -> float:
    previous = q if previous is None else previous
    state = (np.array([q]), np.array([qd]), np.array([previous]))
    intervals = safe_intervals(*state, limits, KP, KD, safety, T, np.array([settles]))
    return float(safe_target(np.array([target]), intervals)[0])


def test_each_constraint_by_hand():
    # at rest at q = 0.8: P's top is q + α(q_hi − q) = 0.8 + 0.5 · 0.2 = 0.9
    assert _safe(2.0, 0.8, 0.0) == pytest.approx(0.9)
    # moving up at 2 rad/s: h = 0.2 − t_b q̇ = 0.2 − 0.06 · 2 = 0.08, so 0.8 + 0.5 · 0.08 − T q̇ = 0.8
    assert _safe(2.0, 0.8, 2.0) == pytest.approx(0.8)
    # held 0.05 above its last target by a load: − max(e, 0) = −0.05, so 0.85 (the bottom gains nothing)
    assert _safe(2.0, 0.8, 0.0, previous=0.75) == pytest.approx(0.85)
    # pushed 0.05 below it near the bottom: P's bottom −0.8 + 0.5 (−0.2) − min(e, 0) = −0.85
    assert _safe(-2.0, -0.8, 0.0, previous=-0.75) == pytest.approx(-0.85)
    # V at rest at q = 0: q* − q <= T α v_max = 0.02 · 0.5 · 10 = 0.1 (P allows 0.5, E 0.5)
    assert _safe(0.3, 0.0, 0.0) == pytest.approx(0.1)
    # V moving down at −6 rad/s: q + T((1 − α) q̇ − α v_max) = 0.02 (−3 − 5) = −0.16 at the least
    # (P's bottom is lower: q − T q̇ − α (q − q_lo − t_b |q̇|) = 0.12 − 0.5 (1 − 0.36) = −0.2)
    assert _safe(-0.5, 0.0, -6.0) == pytest.approx(-0.16)
    # E, without a velocity limit and with α_q = 1 (P: q* in [−1, 1 − t_b q̇] − T q̇ = [−1.08, 0.68]
    # at q̇ = 4): the torque kp (q* − q) − kd q̇ stays in ±10 for q* in [(4 − 10)/20, (4 + 10)/20] =
    # [−0.3, 0.7]
    args = (np.array([0.0]), np.array([4.0]), np.array([0.0]))
    loose = Safety(True, 1.0, 0.5, 0.06, True)
    for target, expected in ((0.8, 0.68), (0.5, 0.5), (-0.9, -0.3)):
        intervals = safe_intervals(*args, NO_VELOCITY_LIMIT, KP, KD, loose, T, np.zeros(1))
        safe = safe_target(np.array([target]), intervals)
        assert float(safe[0]) == pytest.approx(expected), target


def test_the_braking_distance_by_hand():
    # t_b = 0.06 s; no velocity limit, so that V is void. At q = 0.5 moving up at 5 rad/s the joint
    # needs t_b q̇ = 0.3 of its 0.5 to the top: h = 0.2, and P's top is q + α_q h − T q̇ = 0.5 + 0.1
    # − 0.1 = 0.5 (0.65 without the braking distance; E's top is 0.5 + (5 + 10)/20 = 1.25)
    assert _safe(2.0, 0.5, 5.0, limits=NO_VELOCITY_LIMIT) == pytest.approx(0.5)
    # mirrored at the bottom: q = −0.5 moving down at 5 rad/s, P's bottom −0.5 − 0.1 + 0.1 = −0.5
    assert _safe(-2.0, -0.5, -5.0, limits=NO_VELOCITY_LIMIT) == pytest.approx(-0.5)
    # moving away from a limit leaves its braking distance 0: at q = 0.5 moving down at 5 rad/s the
    # top is 0.5 + 0.5 · 0.5 + 0.1 = 0.85, above E's top 0.5 + (−5 + 10)/20 = 0.75, which binds
    assert _safe(2.0, 0.5, -5.0, limits=NO_VELOCITY_LIMIT) == pytest.approx(0.75)


def test_a_joint_that_settles_within_a_step_coasts_only_toward_the_limit_it_moves_to():
    # q = 0.5 moving down at 2 rad/s, no velocity limit: h_hi = 0.5 (moving away: no braking
    # distance); P's top q + α_q h_hi − T q̇ = 0.5 + 0.25 + 0.04 = 0.79 when the joint coasts both
    # ways, 0.75 when it settles and coasts only toward the limit it moves to (E's top is 0.9)
    assert _safe(2.0, 0.5, -2.0, limits=NO_VELOCITY_LIMIT) == pytest.approx(0.79)
    assert _safe(2.0, 0.5, -2.0, limits=NO_VELOCITY_LIMIT, settles=1.0) == pytest.approx(0.75)
    two_way = dataclasses.replace(SAFETY, one_way_coast=False)
    assert _safe(2.0, 0.5, -2.0, safety=two_way, limits=NO_VELOCITY_LIMIT, settles=1.0) == pytest.approx(0.79)
    # toward the limit, both coast: h_hi = 0.5 − 0.06 · 2 = 0.38, top 0.5 + 0.19 − 0.04 = 0.65
    for settles in (0.0, 1.0):
        assert _safe(2.0, 0.5, 2.0, limits=NO_VELOCITY_LIMIT, settles=settles) == pytest.approx(0.65)
    # mirrored at the bottom: q = −0.5 moving up at 2 rad/s, the bottom −0.79 or −0.75
    assert _safe(-2.0, -0.5, 2.0, limits=NO_VELOCITY_LIMIT) == pytest.approx(-0.79)
    assert _safe(-2.0, -0.5, 2.0, limits=NO_VELOCITY_LIMIT, settles=1.0) == pytest.approx(-0.75)


def test_a_pd_settles_within_a_step_if_its_step_response_crosses_its_target_by_then():
    # I = 1, kp = 10⁴: ω = 100 rad/s; kd = 100: ζ = 0.5, first crossing (π − π/3) / (100 √0.75) = 0.02418 s
    kp, inverse_inertia = np.full(4, 1e4), np.ones(4)
    kd = np.array([100.0, 100.0, 0.0, 200.0])  # ζ = 0.5, 0.5, 0 (at π/2 / 100 = 0.0157 s), 1 (never)
    dt = np.array([0.024, 0.0242, 0.016, 1.0])
    settled = [
        settles_within(kp[i : i + 1], kd[i : i + 1], inverse_inertia[i : i + 1], dt[i])[0] for i in range(4)
    ]
    assert settled == [0.0, 1.0, 1.0, 0.0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a passive joint (kp = 0, with or without damping): no warning
        assert settles_within(np.zeros(2), np.array([0.0, 1.0]), np.ones(2), 0.02).tolist() == [0.0, 0.0]


def test_when_the_intervals_do_not_meet_the_effort_limit_wins():
    # q = 0.9 rushing up at 30 rad/s (V asks q* >= 0.9 + 0.02 (15 − 5) = 1.1, P asks <= 0.9 + 0.5
    # (0.1 − 0.06 · 30) − 0.6 = −0.55); E = 0.9 + [(30 − 10)/20, (30 + 10)/20] = [1.9, 2.9]: full
    # braking is beyond reach, and the target E allows nearest to P is its bottom, 1.9: the most
    # braking torque the motor has
    assert _safe(0.0, 0.9, 30.0) == pytest.approx(1.9)


def test_a_safe_target_is_never_changed_and_numpy_and_torch_agree():
    rng = np.random.default_rng(0)
    n = 10_000
    q = rng.uniform(-1.2, 1.2, n)
    state = (q, rng.uniform(-15, 15, n), q + rng.uniform(-0.2, 0.2, n))
    limits = tuple(np.full(n, x[0]) for x in LIMITS)
    target = rng.uniform(-3, 3, n)
    settles = (rng.uniform(size=n) < 0.5).astype(float)  # half the joints coast one way
    intervals = safe_intervals(*state, limits, np.full(n, 20.0), np.full(n, 1.0), SAFETY, T, settles)
    safe = safe_target(target, intervals)
    assert not np.array_equal(safe, target)  # it did change unsafe targets
    np.testing.assert_array_equal(safe_target(safe, intervals), safe)  # a safe target comes back, bit for bit
    inside = np.logical_and.reduce([(low <= target) & (target <= high) for low, high in intervals.values()])
    assert inside.sum() > 100
    np.testing.assert_array_equal(safe[inside], target[inside])  # inside every interval: unchanged
    assert (safe[~inside] != target[~inside]).all()  # outside one: moved
    tensors = [torch.as_tensor(x) for x in (target, *state)]
    torch_limits = tuple(map(torch.as_tensor, limits))
    torch_intervals = safe_intervals(
        *tensors[1:], torch_limits, 20.0, 1.0, SAFETY, T, torch.as_tensor(settles)
    )
    torch_safe = safe_target(tensors[0], torch_intervals)
    np.testing.assert_allclose(torch_safe.numpy(), safe, rtol=0, atol=1e-12)


def _random_walk(
    safety: bool,
    steps: int = 300,
    num_envs: int = 6,
    task: str = "go1-flat",
    seed: int = 1,
    overrides: tuple[str, ...] = (),
):
    """`task` under uniform random actions in ±20 (go1: targets ±5 rad about the default pose): the
    worst excursion past a position limit (rad) and the worst |q̇| / v_max, after each step."""
    cfg = load_task(task, (f"safety.enabled={str(safety).lower()}", *overrides))
    env = LocomotionEnv(cfg, num_envs, device="cpu", seed=seed)
    low, high = env.state.joint_limits.T
    v_max = torch.as_tensor(env.sim.scene.joints.velocity_limit, dtype=torch.float32)
    generator = torch.Generator().manual_seed(0)
    worst, fastest = 0.0, 0.0
    for _ in range(steps):
        env.step(20 * (2 * torch.rand(num_envs, env.num_actions, generator=generator) - 1))
        q = env.state.joint_pos
        worst = max(worst, float(((low - q).clamp(min=0) + (q - high).clamp(min=0)).max()))
        fastest = max(fastest, float((env.state.joint_vel.abs() / v_max).max()))
    return worst, fastest, env.read_log()


def test_under_random_actions_joints_stay_inside_their_ranges_and_below_their_velocity_limits():
    # issue 23: seed 7's walk, where the one-step barrier (t_b = 0) let a calf held down by the body's
    # weight sink 0.039 rad out of its range; over seeds 1 to 15 every walk now stays inside
    worst, fastest, log = _random_walk(safety=True, seed=7)
    assert worst == 0 and fastest <= 1.0
    assert 0.5 < log["Safety/intervention_rate"] <= 1 and log["Safety/mean_correction"] > 0.5
    assert log["Perf/nan_resets"] == 0  # the filter's scalars join the others
    unfiltered, too_fast, log = _random_walk(safety=False, steps=100)
    assert unfiltered > 0.1 and too_fast > 1.0  # the test can fail
    assert not any(key.startswith("Safety/") for key in log)
    assert load_task("go1-flat").safety.braking_time == 0.06
    no_braking = _random_walk(safety=True, seed=7, overrides=("safety.braking_time=0",))[0]
    assert no_braking > 0.01  # and fails without the braking distance


def test_g1_stays_inside_its_ranges_at_its_velocity_alpha_with_its_ankles_coasting_one_way():
    # g1-flat sets α_v = 0.05; at 0.5, seed 4's walk let an ankle roll pass its range by 0.128 rad
    assert load_task("g1-flat").safety.velocity_alpha == 0.05
    worst, fastest, _ = _random_walk(safety=True, task="g1-flat", seed=4)
    assert worst == 0 and fastest <= 1.0
    assert _random_walk(True, task="g1-flat", seed=4, overrides=("safety.velocity_alpha=0.5",))[0] > 0.05
    # g1's ankles alone settle within a step; coasting both ways, seed 21's walk let one pass its range
    env = LocomotionEnv(load_task("g1-flat", ("safety.enabled=true",)), 1, device="cpu")
    assert env.safety is not None
    ankles = ["ankle" in name for name in env.sim.scene.joints.names]
    assert env.safety._settles.tolist() == [float(a) for a in ankles]
    assert _random_walk(True, task="g1-flat", seed=21)[0] == 0
    assert _random_walk(True, task="g1-flat", seed=21, overrides=("safety.one_way_coast=false",))[0] > 0.002


def test_the_log_says_which_constraint_each_target_was_outside():
    env = LocomotionEnv(load_task("go1-flat", ("safety.enabled=true",)), 2, device="cpu", seed=0)
    q = env.state.joint_pos.clone()  # just reset: at rest, q*_prev = q, and every interval holds q
    targets = q.clone()
    # both envs' FR thigh, 0.35 up: past V's T α_v v_max = 0.02 · 0.5 · 30.1 = 0.301, inside P (about
    # 0.2 · 3.6 below its top) and E (23.7 N·m / kp, kp ≤ 38.5)
    targets[:, 1] += 0.35
    targets[1, 0] += 10.0  # env 1's FR hip: past all three; P's top q + 0.2 (0.863 − q) is the lowest
    targets[0, 0] += 0.25  # env 0's FR hip: past P's top (about q + 0.15), inside V and E
    env.safety.log()  # forget the steps before
    buffer = env.safety.correction
    env.safety(targets)
    assert env.safety.correction is buffer  # written in place, where a recorded graph reads it
    log = {name: float(value) for name, value in env.safety.log().items()}
    n = targets.numel()
    hip_top = q[:, 0] + 0.2 * (0.863 - q[:, 0])
    corrections = 2 * (0.35 - 0.301) + float(q[0, 0] + 0.25 - hip_top[0]) + float(q[1, 0] + 10.0 - hip_top[1])
    moved = torch.zeros_like(targets)  # q*_safe − q*, which the safety_correction reward reads
    moved[:, 1] = 0.301 - 0.35
    moved[:, 0] = hip_top - q[:, 0] - torch.tensor([0.25, 10.0])
    torch.testing.assert_close(env.safety.correction, moved, rtol=0, atol=2e-4)
    assert log == pytest.approx(
        {
            "Safety/intervention_rate": 4 / n,
            "Safety/mean_correction": corrections / n,
            "Safety/outside_velocity": 3 / n,
            "Safety/outside_position": 2 / n,
            "Safety/outside_effort": 1 / n,
        },
        rel=1e-4,
    )


def test_bad_settings_are_one_line():
    with pytest.raises(UserInputError, match=r"^safety.position_alpha must be in \(0, 1\], got 0.0$"):
        load_task("go1-flat", ("safety.position_alpha=0",))
    with pytest.raises(UserInputError, match=r"^safety.velocity_alpha must be in \(0, 1\], got 1.5$"):
        load_task("go1-flat", ("safety.velocity_alpha=1.5",))
    with pytest.raises(UserInputError, match=r"^safety.braking_time must be >= 0, got -0.1$"):
        load_task("go1-flat", ("safety.braking_time=-0.1",))
    task = load_task("go1-flat", ("safety.enabled=true",))
    assert dataclasses.replace(task.safety, enabled=False) == load_task("go1-flat").safety  # off by default
