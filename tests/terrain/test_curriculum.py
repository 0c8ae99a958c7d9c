"""Curriculum rules on crafted distances, and every tile's spawn above the ground."""

from __future__ import annotations

import mujoco
import torch

from locomotion.config import TerrainConfig
from locomotion.robot import load_robot
from locomotion.sim.scene import build_scene
from locomotion.terrain.curriculum import TerrainCurriculum, next_levels
from locomotion.terrain.grid import generate
from locomotion.terrain.tiles import TILE_TYPES


def test_promote_demote_and_wrap():
    level = torch.tensor([3, 3, 3, 0, 9, 5])
    walked = torch.tensor([4.5, 2.0, 1.0, 0.0, 5.0, 4.0])  # m; half a tile is 4 m
    commanded = torch.tensor([10.0, 3.0, 3.0, 10.0, 10.0, 20.0])  # m; half of it is the demote bar
    random_level = torch.tensor([7, 7, 7, 7, 2, 7])
    restart = torch.ones(6, dtype=torch.bool)
    new = next_levels(level, walked, commanded, 8.0, 10, random_level, restart)
    # farther than 4 m: up; 2 of 3 m: stays; 1 of 3 m: down; level 0 cannot go lower;
    # past the top: a random level; exactly half a tile is not farther than it, 4 of 20 m: down
    assert new.tolist() == [4, 3, 2, 0, 2, 4]
    # without a restart, the solver of the top level stays on it; the others move as before
    assert next_levels(level, walked, commanded, 8.0, 10, random_level, ~restart).tolist() == [
        4,
        3,
        2,
        0,
        9,
        4,
    ]
    # exactly half the commanded distance is not below it: the robot stays
    assert next_levels(
        level[:1], torch.tensor([2.0]), torch.tensor([4.0]), 8.0, 10, random_level[:1], restart[:1]
    ).tolist() == [3]


def settle(num_levels: int, top_level_restart: float) -> tuple[float, float]:
    """Mean level and share on the top two levels of 20000 robots promoted every episode, averaged
    over episodes 100-300, when top-level solvers restart with probability `top_level_restart`."""
    n, generator = 20000, torch.Generator().manual_seed(0)
    level, means, top_two = torch.randint(0, 5, (n,), generator=generator), [], []
    far = torch.full((n,), 10.0)  # every robot walks more than half a tile, every episode
    for _ in range(300):
        random_level = torch.randint(0, num_levels, (n,), generator=generator)
        restart = torch.rand(n, generator=generator) < top_level_restart
        level = next_levels(level, far, far, 8.0, num_levels, random_level, restart)
        means.append(level.float().mean().item())
        top_two.append((level >= num_levels - 2).float().mean().item())
    return sum(means[100:]) / 200, sum(top_two[100:]) / 200


def test_a_policy_promoted_every_episode_settles_at_two_thirds_of_the_top_level():
    # Restarts are uniform, so level k holds the robots that restarted at or below it: its share is
    # ∝ k + 1, and the mean is Σ k (k + 1) / Σ (k + 1) = 2 (L − 1) / 3, i.e. 6 for 10 levels; the
    # top two levels hold (9 + 10) / 55 = 0.345 of the robots.
    mean, top_two = settle(10, top_level_restart=1.0)
    assert abs(mean - 6.0) < 0.02 and abs(top_two - 19 / 55) < 0.005


def test_top_level_solvers_that_stay_hold_the_top_levels():
    # With restart probability p, level k < L − 1 holds (k + 1) p π / L and the top level π, so
    # π = 1 / (1 + p (L − 1) / 2). For L = 10, p = 0.5: π = 1 / 3.25 = 0.3077, level 8 holds
    # 9 · 0.5 π / 10 = 0.1385 (top two: 0.4462), and the mean is 0.5 π / 10 · Σ k (k + 1) + 9 π
    # = 0.01538 · 240 + 2.769 = 6.462.
    mean, top_two = settle(10, top_level_restart=0.5)
    assert abs(mean - 6.462) < 0.02 and abs(top_two - 0.4462) < 0.005
    assert settle(10, top_level_restart=0.0) == (9.0, 1.0)  # p = 0: every robot ends on the top level


def test_curriculum_off_spreads_robots_over_levels():
    terrain = generate(TerrainConfig(kind="grid", num_levels=10, num_cols=2))
    curriculum = TerrainCurriculum(
        terrain, TerrainConfig(curriculum=False), 2000, "cpu", torch.Generator().manual_seed(0)
    )
    curriculum.update(torch.ones(2000, dtype=torch.bool), torch.zeros(2000), torch.zeros(2000))
    shares = torch.bincount(curriculum.level, minlength=10) / 2000
    assert shares.min() > 0.07 and shares.max() < 0.13
    # and it starts them on every level, not only up to max_init_level
    start = TerrainCurriculum(
        terrain,
        TerrainConfig(curriculum=False, max_init_level=3),
        2000,
        "cpu",
        torch.Generator().manual_seed(0),
    )
    assert start.level.min() == 0 and start.level.max() == 9
    log = curriculum.log()
    assert set(log) >= {"Curriculum/mean_level", "Curriculum/level_0", "Curriculum/level_9"}


def test_curriculum_starts_low():
    terrain = generate(TerrainConfig(kind="grid", num_levels=10, num_cols=2))
    curriculum = TerrainCurriculum(terrain, TerrainConfig(max_init_level=3), 500, "cpu", torch.Generator())
    assert curriculum.level.max() <= 3


def test_restored_levels_carry_over_to_another_number_of_envs():
    terrain = generate(TerrainConfig(kind="grid", num_levels=10, num_cols=2))
    curriculum = TerrainCurriculum(terrain, TerrainConfig(), 1000, "cpu", torch.Generator().manual_seed(0))
    curriculum.restore(torch.tensor([3, 7, 7, 7]))  # saved by a run of 4 envs
    shares = torch.bincount(curriculum.level, minlength=10) / 1000
    assert shares[[3, 7]].sum() == 1 and 0.2 < shares[3] < 0.3


def test_a_robot_spawned_on_any_tile_starts_above_the_ground():
    types = {name: 1.0 for name in TILE_TYPES}
    terrain = generate(TerrainConfig(kind="grid", num_levels=10, num_cols=len(types), proportions=types))
    scene = build_scene(load_robot("go1"), terrain=terrain)
    model, data = scene.model, mujoco.MjData(scene.model)
    origins = terrain.spawn_origins()
    for level in range(terrain.num_levels):
        for col in range(terrain.num_cols):
            data.qpos[:] = scene.home_qpos
            data.qpos[:3] += origins[level, col]
            mujoco.mj_forward(model, data)
            penetrating = [data.contact[k].dist for k in range(data.ncon) if data.contact[k].dist < 0]
            assert not penetrating, (terrain.column_types[col], level, penetrating)
            assert data.qpos[2] > terrain.height_at(*origins[level, col, :2])


def test_origins_are_the_tiles_of_each_envs_level_and_column_and_pinned_tiles_stay():
    terrain = generate(TerrainConfig(kind="grid", num_levels=4, num_cols=3))
    curriculum = TerrainCurriculum(terrain, TerrainConfig(), 5, "cpu", torch.Generator().manual_seed(0))
    assert curriculum.column.tolist() == [0, 1, 2, 0, 1]  # env i on column i mod 3
    curriculum.level.copy_(torch.tensor([0, 3, 1, 2, 0]))
    table = torch.as_tensor(terrain.spawn_origins(), dtype=torch.float32)
    torch.testing.assert_close(curriculum.origins(), table[[0, 3, 1, 2, 0], [0, 1, 2, 0, 1]])
    # tile centres: ((c + 0.5) · 8 m, (level + 0.5) · 8 m)
    torch.testing.assert_close(curriculum.origins()[1, :2], torch.tensor([12.0, 28.0]))
    curriculum.pin(torch.tensor([2, 2, 2, 2, 2]), torch.tensor([1, 1, 1, 1, 1]))
    everyone = torch.ones(5, dtype=torch.bool)
    curriculum.update(everyone, torch.full((5,), 100.0), torch.zeros(5))  # would promote everyone
    assert curriculum.level.tolist() == [2] * 5 and curriculum.column.tolist() == [1] * 5
    torch.testing.assert_close(curriculum.origins(), table[2, 1].expand(5, 3))


def test_the_log_holds_the_mean_level_the_top_two_levels_share_and_each_levels_share():
    terrain = generate(TerrainConfig(kind="grid", num_levels=5, num_cols=2))
    curriculum = TerrainCurriculum(terrain, TerrainConfig(), 4, "cpu", torch.Generator())
    curriculum.level.copy_(torch.tensor([0, 2, 1, 4]))
    log = {key: float(value) for key, value in curriculum.log().items()}
    assert log == {
        "Curriculum/mean_level": 1.75,
        "Curriculum/top_two_share": 0.25,  # levels 3 and 4
        "Curriculum/level_0": 0.25,
        "Curriculum/level_1": 0.25,
        "Curriculum/level_2": 0.25,
        "Curriculum/level_3": 0.0,
        "Curriculum/level_4": 0.25,
    }


def test_only_the_ended_episodes_move_and_the_first_levels_reach_every_allowed_one():
    terrain = generate(TerrainConfig(kind="grid", num_levels=10, num_cols=2))
    curriculum = TerrainCurriculum(terrain, TerrainConfig(), 4, "cpu", torch.Generator())
    curriculum.level.copy_(torch.tensor([3, 3, 3, 3]))
    far, commanded = torch.full((4,), 5.0), torch.full((4,), 10.0)
    curriculum.update(torch.tensor([True, False, True, False]), far, commanded)
    assert curriculum.level.tolist() == [4, 3, 4, 3]
    # Initial levels: uniform over 0..max_init_level, capped at the top level.
    for max_init, top in ((3, 3), (20, 9)):
        start = TerrainCurriculum(
            terrain, TerrainConfig(max_init_level=max_init), 2000, "cpu", torch.Generator().manual_seed(0)
        )
        assert start.level.min() == 0 and start.level.max() == top


def test_restored_levels_of_as_many_envs_are_taken_as_they_are():
    terrain = generate(TerrainConfig(kind="grid", num_levels=10, num_cols=2))
    curriculum = TerrainCurriculum(terrain, TerrainConfig(), 4, "cpu", torch.Generator())
    curriculum.restore(torch.tensor([9, 0, 5, 7]))
    assert curriculum.level.tolist() == [9, 0, 5, 7]


def test_levels_are_drawn_from_the_generator_given():
    terrain = generate(TerrainConfig(kind="grid", num_levels=10, num_cols=2))

    def levels(seed: int) -> list[int]:
        cfg = TerrainConfig(top_level_restart=0.5)
        curriculum = TerrainCurriculum(terrain, cfg, 64, "cpu", torch.Generator().manual_seed(seed))
        torch.rand(100)  # the global generator moves on in between: it must not matter
        curriculum.level.fill_(9)  # every robot solves the top level: whether it restarts is drawn
        curriculum.update(torch.ones(64, dtype=torch.bool), torch.full((64,), 10.0), torch.zeros(64))
        return curriculum.level.tolist()

    assert levels(5) == levels(5) and levels(5) != levels(6)
