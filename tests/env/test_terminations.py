"""Termination terms against hand-computed values on crafted states."""

from __future__ import annotations

import math
from types import SimpleNamespace

import torch

from locomotion.env import terminations


def crafted(**state) -> SimpleNamespace:
    """Three envs on ground of height 0.1 m, holding what the termination terms read."""
    env = SimpleNamespace(state=SimpleNamespace(**state))
    env.ground_height = lambda xy: torch.full(xy.shape[:-1], 0.1)
    return env


def test_fall_contact_fires_when_any_fall_body_touches():
    touching = torch.tensor([[False, False, False], [False, True, False], [True, True, True]])
    env = crafted(fall_contact=touching)
    assert terminations.fall_contact(env).tolist() == [False, True, True]


def test_bad_orientation_compares_the_tilt_with_its_limit():
    # Tilts of 0.5, 0.9 and 1.1 rad about the y axis; cos θ = 1 − 2 y² with y = sin(θ/2)
    angles = torch.tensor([0.5, 0.9, 1.1])
    zero = torch.zeros(3)
    env = crafted(base_quat=torch.stack([torch.cos(angles / 2), zero, torch.sin(angles / 2), zero], 1))
    assert terminations.bad_orientation(env, limit=1.0).tolist() == [False, False, True]
    assert terminations.bad_orientation(env, limit=0.7).tolist() == [False, True, True]
    assert terminations.bad_orientation(env).tolist() == [False, False, True]  # limit 1 rad by default
    upside_down = crafted(base_quat=torch.tensor([[0.0, 1.0, 0.0, 0.0]]))
    assert terminations.bad_orientation(upside_down, limit=math.pi - 0.01).tolist() == [True]
    assert terminations.bad_orientation(upside_down, limit=math.pi).tolist() == [False]  # not more than π


def test_base_too_low_measures_from_the_ground_under_the_base():
    # Bases at 0.25, 0.35 and 0.45 m over ground at 0.1 m: 0.15, 0.25 and 0.35 m above it
    env = crafted(base_pos=torch.tensor([[0.0, 0.0, 0.25], [1.0, 2.0, 0.35], [3.0, 0.0, 0.45]]))
    assert terminations.base_too_low(env, min_height=0.3).tolist() == [True, True, False]
    assert terminations.base_too_low(env, min_height=0.2).tolist() == [True, False, False]
    at_the_limit = crafted(base_pos=torch.tensor([[0.0, 0.0, 0.375]]))  # 0.25 m up, exactly in float32
    at_the_limit.ground_height = lambda xy: torch.full(xy.shape[:-1], 0.125)
    assert terminations.base_too_low(at_the_limit, min_height=0.25).tolist() == [False]
