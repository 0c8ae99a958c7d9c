"""Velocity commands: ranges, standing envs, heading control, resampling and the curriculum."""

from __future__ import annotations

import dataclasses
import math

import torch

from locomotion.config import CommandConfig, CommandCurriculumConfig
from locomotion.env.commands import VelocityCommand

N = 256


def make(**fields) -> VelocityCommand:
    cfg = dataclasses.replace(CommandConfig(), **fields)
    return VelocityCommand(cfg, N, "cpu", torch.Generator().manual_seed(0))


def test_draws_stay_in_range_and_standing_envs_get_zero():
    commands = make(
        lin_vel_x=(0.5, 1.0), lin_vel_y=(-0.2, 0.2), ang_vel_z=(-1.0, -0.5), standing_fraction=0.25
    )
    commands.resample(torch.ones(N, dtype=torch.bool))
    moving = ~commands.standing
    assert 0.15 < commands.standing.float().mean() < 0.35
    assert (commands.value[commands.standing] == 0).all()
    vx, vy, wz = commands.value[moving].unbind(1)
    assert (vx >= 0.5).all() and (vx <= 1.0).all() and (vy.abs() <= 0.2).all() and (wz <= -0.5).all()


def test_heading_targets_are_drawn_over_the_whole_circle():
    commands = make(heading=True)
    commands.resample(torch.ones(N, dtype=torch.bool))
    heading = commands.heading_target
    assert (heading.abs() <= math.pi).all()
    # 256 uniform draws on (−π, π): each quarter of the circle gets about 64
    quarters = torch.histc(heading, bins=4, min=-math.pi, max=math.pi)
    assert (quarters > 40).all(), quarters


def test_commands_are_resampled_when_their_time_is_up():
    commands = make(resample_s=(1.0, 1.0), standing_fraction=0.0)
    commands.resample(torch.ones(N, dtype=torch.bool))
    first = commands.value.clone()
    commands.update(0.5, torch.zeros(N))
    assert torch.equal(commands.value, first)
    commands.update(0.5, torch.zeros(N))
    assert (commands.value != first).all(dim=1).float().mean() > 0.9


def test_heading_mode_steers_the_yaw_rate_toward_the_heading():
    commands = make(heading=True, heading_stiffness=0.5, ang_vel_z=(-1.0, 1.0), standing_fraction=0.0)
    commands.resample(torch.ones(N, dtype=torch.bool))
    commands.heading_target[:3] = torch.tensor([1.0, 3.0, -3.0])
    yaw = torch.zeros(N)
    yaw[:3] = torch.tensor([0.5, -3.0, 3.0])
    commands.update(0.02, yaw)
    # ωz = clip(0.5 · wrap(ψ* − ψ), −1, 1): 0.25; wrap(6) = 6 − 2π → −0.14; wrap(−6) → +0.14
    expected = torch.tensor([0.25, 0.5 * (6 - 2 * math.pi), -0.5 * (6 - 2 * math.pi)])
    torch.testing.assert_close(commands.value[:3, 2], expected)


def test_heading_rates_clip_at_both_ends_and_held_or_standing_envs_are_not_steered():
    commands = make(heading=True, heading_stiffness=2.0, ang_vel_z=(-1.0, 1.0), standing_fraction=0.0)
    commands.resample(torch.ones(N, dtype=torch.bool))
    commands.heading_target[:5] = torch.tensor([1.5, -1.5, 1.5, 1.5, 1.5])
    commands.hold(torch.arange(N) == 2, torch.tensor([0.3, 0.0, 0.7]))
    commands.hold(torch.arange(N) == 3, torch.tensor([0.3, 0.0, -0.7]))  # env 2 stays held
    commands.standing[4], commands.value[4] = True, 0.0
    commands.update(0.02, torch.zeros(N))
    # ωz = clip(2 · ±1.5, −1, 1) = ±1 for envs 0 and 1; held envs 2 and 3 and standing env 4 keep theirs
    torch.testing.assert_close(commands.value[:5, 2], torch.tensor([1.0, -1.0, 0.7, -0.7, 0.0]))
    commands.release(torch.arange(N) == 2)
    assert commands.held[:5].tolist() == [False, False, False, True, False]


def test_curriculum_widens_vx_when_told_up_to_its_maximum():
    commands = make(lin_vel_x=(-1.0, 1.0), curriculum=CommandCurriculumConfig(True, (-1.2, 1.5), 0.25, 0.8))
    commands.widen(torch.tensor(False))
    torch.testing.assert_close(commands.ranges[0], torch.tensor([-1.0, 1.0]))
    commands.widen(torch.tensor(True))  # one step of 0.25 at both ends; the low end stops at -1.2
    torch.testing.assert_close(commands.ranges[0], torch.tensor([-1.2, 1.25]))
    for _ in range(5):
        commands.widen(torch.tensor(True))
    torch.testing.assert_close(commands.ranges[0], torch.tensor([-1.2, 1.5]))
