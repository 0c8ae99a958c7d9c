"""Every task steps; terminations, timeouts and faulted worlds are kept apart; play differs from train;
partial resets, the terrain curriculum, a terrain task's heightfield and curriculum state."""

from __future__ import annotations

import dataclasses
import math

import mujoco_warp as mjw
import pytest
import torch

from locomotion.config import bundled_tasks, for_play, load_task
from locomotion.env.env import LocomotionEnv
from locomotion.rotations import rotate

NUM_ENVS = 4  # as conftest.py's go1_env has


@pytest.mark.parametrize("task_name", sorted(bundled_tasks()))
def test_every_task_resets_and_steps(task_name):
    task = load_task(task_name)
    for cfg in (task, for_play(task)):
        env = LocomotionEnv(cfg, NUM_ENVS, device="cpu")
        generator = torch.Generator().manual_seed(0)
        for _ in range(5):
            result = env.step(torch.randn(NUM_ENVS, env.num_actions, generator=generator))
        dims = env.observations.dims()
        for group, obs in result.obs.items():
            assert obs.shape == (NUM_ENVS, dims[group]) and torch.isfinite(obs).all(), group
        assert result.reward.shape == (NUM_ENVS,) and torch.isfinite(result.reward).all()
        assert result.terminated.dtype == torch.bool and result.truncated.dtype == torch.bool
        # Faulted worlds are reset with finite, zeroed values: only the count shows that none was.
        assert env.read_log()["Perf/nan_resets"] == 0, task_name
        assert env.num_actions == len(env.sim.scene.joints.names)


def test_play_mode_has_no_noise_or_randomization():
    task = load_task("go1-flat")
    train_env = LocomotionEnv(task, NUM_ENVS, device="cpu")
    play_env = LocomotionEnv(for_play(task), NUM_ENVS, device="cpu")
    friction = train_env.sim.geom_friction[:, 0, 0]
    assert friction.unique().numel() == NUM_ENVS  # drawn per world
    assert (play_env.sim.geom_friction[:, 0, 0] == play_env.sim.scene.model.geom_friction[0, 0]).all()
    gains = play_env.sim.actuator_gainprm[:, :, 0]
    torch.testing.assert_close(
        gains, torch.as_tensor(play_env.sim.scene.joints.kp, dtype=torch.float32).expand_as(gains)
    )
    # Without noise, two observations of the same state agree; with it they differ.
    assert torch.equal(
        play_env.observations.compute(play_env)["policy"], play_env.observations.compute(play_env)["policy"]
    )
    assert not torch.equal(
        train_env.observations.compute(train_env)["policy"],
        train_env.observations.compute(train_env)["policy"],
    )


def test_base_velocities_are_in_the_base_frame(go1_env):
    env = go1_env
    yaw = math.pi / 2
    qpos = env.sim.qpos.clone()
    qpos[:, 3:7] = torch.tensor([math.cos(yaw / 2), 0, 0, math.sin(yaw / 2)])
    qvel = torch.zeros_like(env.sim.qvel)
    qvel[:, 0] = 1.0  # world +x, which is the base's −y after a 90° yaw
    env.sim.reset(torch.ones(NUM_ENVS, dtype=torch.bool), qpos, qvel)
    env.state.update()
    torch.testing.assert_close(env.state.base_lin_vel[0], torch.tensor([0.0, -1.0, 0.0]), atol=1e-6, rtol=0)
    torch.testing.assert_close(env.state.projected_gravity[0], torch.tensor([0.0, 0.0, -1.0]))
    # and back: the base frame's x axis points along world +y
    torch.testing.assert_close(
        rotate(env.state.base_quat[:1], torch.tensor([[1.0, 0, 0]]))[0],
        torch.tensor([0.0, 1, 0]),
        atol=1e-6,
        rtol=0,
    )
    env.reset()


def test_timeout_truncates_and_fall_terminates(go1_env):
    env = go1_env
    env.reset()
    env.read_log()  # forget the episodes of earlier tests
    env.episode_length[0] = env.max_episode_steps - 1  # env 0 reaches its time limit this step
    qpos = env.sim.qpos.clone()
    qpos[1, 2] = 0.05  # env 1: base on the ground, upside down
    qpos[1, 3:7] = torch.tensor([0.0, 1.0, 0.0, 0.0])
    env.sim.reset(torch.tensor([False, True, False, False]), qpos)
    result = env.step(torch.zeros(NUM_ENVS, env.num_actions))
    assert result.truncated.tolist() == [True, False, False, False]
    assert result.terminated.tolist() == [False, True, False, False]
    assert env.episode_length[:2].tolist() == [0, 0]  # both started new episodes
    # Two episodes ended, one by a fall (the base on the ground, upside down), one by the time limit.
    log = env.read_log()
    assert log["Episode_Termination/fall_contact"] == 0.5
    assert log["Episode_Termination/bad_orientation"] == 0.5
    assert env.read_log().keys().isdisjoint(log.keys() - {"Perf/nan_resets"})  # read once


def _nan(env: LocomotionEnv) -> None:
    env.sim.qvel[2, 8] = float("nan")


def _overflow(env: LocomotionEnv) -> None:
    # As the solver marks a world whose constraint rows overflowed (`d.overflow`, a per-world bitmask;
    # tests/sim/test_batched.py makes a real one).
    env.sim._overflow[2] = int(mjw.OverflowType.NEFC)


@pytest.mark.parametrize("fault", [_nan, _overflow], ids=["nan", "overflow"])
def test_faulted_world_is_reset_counted_and_never_learned_from(go1_env, fault):
    env = go1_env
    env.reset()
    env.step(torch.zeros(NUM_ENVS, env.num_actions))
    fault(env)
    before = int(env.nan_resets)
    result = env.step(torch.zeros(NUM_ENVS, env.num_actions))
    assert result.truncated.tolist() == [False, False, True, False]  # bootstrapped, not a fall
    assert not result.terminated.any()
    assert result.reward[2] == 0.0 and (env.rewards.last[2] == 0).all()
    assert env.episode_length.tolist() == [2, 2, 0, 2]  # world 2 started again
    assert all(torch.isfinite(obs).all() for obs in result.obs.values())
    assert torch.isfinite(env.sim.qpos).all() and not env.sim.faults().any()
    assert env.read_log()["Perf/nan_resets"] == before + 1
    env.step(torch.zeros(NUM_ENVS, env.num_actions))
    assert env.read_log()["Perf/nan_resets"] == before + 1  # a count so far, not the last step's


def test_a_reset_of_some_envs_leaves_the_others_running(go1_env):
    env = go1_env
    env.reset()
    for _ in range(3):
        env.step(torch.full((NUM_ENVS, env.num_actions), 0.1))
    qpos, qvel = env.sim.qpos.clone(), env.sim.qvel.clone()
    obs = env.reset(torch.tensor([True, False, False, False]))
    assert obs is env.obs and env.episode_length.tolist() == [0, 3, 3, 3]
    assert torch.equal(env.sim.qpos[1:], qpos[1:]) and not torch.equal(env.sim.qpos[0], qpos[0])
    assert torch.equal(env.sim.qvel[1:], qvel[1:])
    # env 0 starts from rest but for the start state's base-velocity noise, uniform in ±0.3
    base_velocity = env.sim.qvel[0, :6]
    assert 0 < base_velocity.abs().max() <= 0.3 and env.sim.qvel[0, 6:].abs().max() < 1e-6
    for actions in (env.actions, env.last_actions):  # its actions start again from zero
        assert not actions[0].any() and (actions[1:] == 0.1).all()


def test_a_new_env_is_seeded_0_and_a_new_episode_starts_a_fresh_observation_history():
    """Built without a seed, an env draws as seed 0 and nothing is terminated before its first step.
    With two frames of history, an env that starts an episode, by reset() or by a timeout in step(),
    sees its first frame twice; the others go on with their last frame and the new one."""
    env = LocomotionEnv(load_task("go1-flat", ("observations.policy.history=2",)), 2, device="cpu")
    assert env.generator.initial_seed() == 0
    assert env.terminated.dtype == torch.bool and env.terminated.tolist() == [False, False]
    assert env.episode_length.dtype == env.nan_resets.dtype == torch.long  # counts
    frame = env.observations.dims()["policy"] // 2

    def previous_and_newest(obs):
        return obs["policy"][:, :frame], obs["policy"][:, frame:]

    previous, newest = previous_and_newest(env.obs)
    assert torch.equal(previous, newest)  # construction starts every episode
    actions = torch.zeros(2, env.num_actions)
    env.step(actions)
    previous, newest = previous_and_newest(env.reset(torch.tensor([True, False])))
    assert torch.equal(previous[0], newest[0]) and not torch.equal(previous[1], newest[1])
    env.episode_length[1] = env.max_episode_steps - 1
    result = env.step(actions)
    assert result.truncated.tolist() == [False, True]
    previous, newest = previous_and_newest(result.obs)
    assert torch.equal(previous[1], newest[1]) and not torch.equal(previous[0], newest[0])


@pytest.mark.parametrize(
    ("per_s", "ended", "widened"),
    [(0.8, 1, True), (0.8, 2, True), (0.75, 2, False), (0.7, 2, False), (0.8, 0, False)],
    ids=["above-one-env", "above-two-envs", "at", "below", "no-episode-ended"],
)
def test_the_command_curriculum_widens_vx_when_ended_episodes_track_above_the_threshold(
    go1_env, monkeypatch, per_s, ended, widened
):
    """go1-flat's judge, track_lin_vel_xy, earns at most its weight 1.5 per second; at a threshold of
    0.5 the bar is 0.75 per second. 0.75 and the sums of the case at the bar (15, 30, 1.5) are exact
    in float32, so that case lands on the bar exactly. Envs 0 and 1 are reset; the first `ended` of
    them close episodes of `per_s` (the episode sum is per_s × 20 s). With none ended, env 0's sum is
    there but ran no step: it has not ended, and is not judged."""
    env = go1_env
    curriculum = dataclasses.replace(env.cfg.commands.curriculum, enabled=True, threshold=0.5)
    commands = dataclasses.replace(env.cfg.commands, curriculum=curriculum)
    monkeypatch.setattr(env, "cfg", dataclasses.replace(env.cfg, commands=commands))
    assert env.cfg.rewards["track_lin_vel_xy"].weight == 1.5
    ranges = env.commands.ranges.clone()
    try:
        env.reset()
        env.commands.ranges[0] = torch.tensor([-1.0, 1.0])
        judge = env.rewards.names.index("track_lin_vel_xy")
        env.rewards.episode_sums[: max(ended, 1), judge] = per_s * env.cfg.episode_length_s
        env.episode_length[:ended] = 10
        env.reset(torch.tensor([True, True, False, False]))
        expected = [-1.1, 1.1] if widened else [-1.0, 1.0]
        torch.testing.assert_close(env.commands.ranges[0], torch.tensor(expected))
    finally:
        env.commands.ranges.copy_(ranges)


def test_held_commands_stay_until_released(go1_env):
    env = go1_env
    everyone = torch.ones(NUM_ENVS, dtype=torch.bool)
    env.commands.hold(everyone, torch.tensor([0.7, 0.0, 0.2]))
    env.reset()
    for _ in range(3):
        env.step(torch.zeros(NUM_ENVS, env.num_actions))
    torch.testing.assert_close(env.commands.value, torch.tensor([[0.7, 0.0, 0.2]] * NUM_ENVS))
    env.commands.release(everyone)
    assert not env.commands.held.any()


def test_go1_flat_sums_its_terms_times_dt_and_clips_the_total_at_zero(go1_env):
    env = go1_env
    env.reset()
    qvel = torch.zeros_like(env.sim.qvel)
    qvel[0, 2] = 3.0  # env 0 thrown upward at 3 m/s
    env.sim.reset(torch.tensor([True, False, False, False]), env.sim.qpos.clone(), qvel)
    result = env.step(torch.zeros(NUM_ENVS, env.num_actions))
    # lin_vel_z: weight −2 per second, times v_z² and dt = 0.02 s
    v_z = env.state.base_lin_vel[0, 2]
    lin_vel_z = env.rewards.last[0, env.rewards.names.index("lin_vel_z")]
    torch.testing.assert_close(lin_vel_z, -2.0 * v_z**2 * 0.02)
    # ≈ −0.3, against at most (1.5 + 0.75 + 0.25 · air time) · 0.02 ≈ 0.05 of the positive terms
    assert env.rewards.last[0].sum() < -0.2 and v_z > 2.5
    assert env.cfg.only_positive_rewards and result.reward[0] == 0.0
    torch.testing.assert_close(result.reward[1:], env.rewards.last[1:].sum(dim=1).clamp(min=0))


def test_the_terrain_curriculum_judges_the_distance_from_each_spawn_tile():
    env = LocomotionEnv(for_play(load_task("go1-rough")), NUM_ENVS, device="cpu")
    curriculum = env.terrain_curriculum
    curriculum.level.fill_(3)
    env.reset()  # every robot on its column's level-3 tile: centres ((c + 0.5) 8 m, 3.5 · 8 m)
    torch.testing.assert_close(
        env.origins[:, :2], torch.tensor([[4.0, 28.0], [12.0, 28.0], [20.0, 28.0], [28.0, 28.0]])
    )
    # Robots 5 m, 1 m, 3 m and 4.5 m from their tile's centre, commanded 0.5, 0.5, 0 and 1 m/s for 20 s
    # (robot 2 to turn on the spot: a yaw rate asks for no distance)
    offsets = torch.tensor([[5.0, 0.0], [0.0, 1.0], [-3.0, 0.0], [0.0, -4.5]])
    qpos = env.sim.qpos.clone()
    qpos[:, :2] = env.origins[:, :2] + offsets
    env.sim.reset(torch.ones(NUM_ENVS, dtype=torch.bool), qpos)
    env.commands.value.copy_(
        torch.tensor([[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    )
    env.episode_length.fill_(100)  # the episodes ran
    env.reset()
    # Past half a tile (4 m): up. 1 m of 10 commanded: down. 3 m of 0: stays. 4.5 m: up.
    assert curriculum.level.tolist() == [4, 2, 3, 4]
    # and each robot starts its next episode on its new tile
    torch.testing.assert_close(
        env.origins[:, :2], torch.tensor([[4.0, 36.0], [12.0, 20.0], [20.0, 28.0], [28.0, 36.0]])
    )
    torch.testing.assert_close(env.sim.qpos[:, :2], env.origins[:, :2])


def _small_rough_env() -> LocomotionEnv:
    # a 2 x 2 grid, and a physics step and decimation other than the defaults (5 ms, 4)
    grid = ("terrain.num_levels=2", "terrain.num_cols=2", "terrain.max_init_level=1")
    overrides = (*grid, "sim.dt=0.004", "sim.decimation=2")
    return LocomotionEnv(load_task("go1-rough", overrides), NUM_ENVS, device="cpu")


def test_a_terrain_task_builds_its_heightfield_at_its_own_step_and_records_it(go1_env):
    env = _small_rough_env()
    terrain = env.sim.scene.terrain
    assert terrain is not None and env.sim.scene.model.nhfield == 1
    assert env.sim.scene.model.opt.timestep == pytest.approx(0.004) and env.sim.decimation == 2
    heights, origin_and_resolution = env.terrain_record()
    assert heights is terrain.heights and origin_and_resolution.dtype == "float32"
    # the ground under a sample point [row, col] is that sample's height: here the highest one
    row, col = divmod(int(heights.argmax()), heights.shape[1])
    xy = torch.tensor(
        [terrain.origin[0] + col * terrain.resolution, terrain.origin[1] + row * terrain.resolution]
    )
    assert env.ground_height(xy).item() == pytest.approx(heights.max(), abs=1e-5) and heights.max() > 0.1
    assert origin_and_resolution.tolist() == pytest.approx([*terrain.origin, terrain.resolution])
    flat_heights, flat_origin = go1_env.terrain_record()  # a plane: empty arrays of the same kinds
    assert flat_heights.shape == (0, 0) and flat_origin.shape == (0,)
    assert flat_heights.dtype == flat_origin.dtype == "float32"


def test_curriculum_state_goes_from_one_env_to_another(go1_env):
    source, target = _small_rough_env(), _small_rough_env()
    ranges, levels = source.commands.ranges * 0.5, 1 - target.terrain_curriculum.level  # not as it starts
    source.commands.ranges.copy_(ranges)
    source.terrain_curriculum.level.copy_(levels)
    state = source.curriculum_state()
    source.commands.ranges.zero_()  # the state is a copy: what the curricula were at the call
    source.terrain_curriculum.level.zero_()
    assert set(state) == {"command_ranges", "terrain_levels"}
    target.load_curriculum_state(state)
    assert torch.equal(target.commands.ranges, ranges) and torch.equal(
        target.terrain_curriculum.level, levels
    )
    flat = go1_env.curriculum_state()
    assert set(flat) == {"command_ranges"} and flat["command_ranges"] is not go1_env.commands.ranges
