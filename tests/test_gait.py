"""The gait measures of eval against hand-computed values on crafted steps."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import torch

from locomotion.gait import GaitMetrics, cost_of_transport, mechanical_power, roll_pitch

DT = 0.02


def test_roll_and_pitch_of_single_axis_rotations():
    roll, pitch = roll_pitch(torch.tensor([[math.cos(0.15), math.sin(0.15), 0.0, 0.0]]))  # 0.3 rad about x
    torch.testing.assert_close((roll, pitch), (torch.tensor([0.3]), torch.tensor([0.0])))
    roll, pitch = roll_pitch(torch.tensor([[math.cos(0.1), 0.0, math.sin(0.1), 0.0]]))  # 0.2 rad about y
    torch.testing.assert_close((roll, pitch), (torch.tensor([0.0]), torch.tensor([0.2])))


def test_power_is_the_sum_of_absolute_joint_powers_and_cot_divides_by_weight_times_speed():
    # P = |2 · 1| + |−3 · 2| = 8 W
    assert mechanical_power(torch.tensor([[2.0, -3.0]]), torch.tensor([[1.0, 2.0]])).item() == 8.0
    assert cost_of_transport(40.0, mass=10.0, gravity=10.0, speed=0.5) == 0.8  # 40 / (10 · 10 · 0.5)
    assert math.isnan(cost_of_transport(40.0, mass=10.0, gravity=10.0, speed=0.05))  # standing


def crafted_env():
    """One robot of 10 kg under g = 10, one foot, two joints, on flat ground."""
    state = SimpleNamespace(
        foot_contact=torch.tensor([[True]]),
        sensors={"foot_vel": torch.zeros(1, 1, 3)},
        base_pos=torch.tensor([[0.0, 0.0, 0.3]]),
        base_quat=torch.tensor([[1.0, 0.0, 0.0, 0.0]]),
        joint_torque=torch.tensor([[3.0, 4.0]]),
        joint_vel=torch.tensor([[1.0, -1.0]]),
        base_lin_vel=torch.tensor([[0.6, 0.8, 0.0]]),
    )
    sim = SimpleNamespace(
        body_mass=torch.tensor([[0.0, 10.0]]),
        scene=SimpleNamespace(
            model=SimpleNamespace(opt=SimpleNamespace(gravity=np.array([0.0, 0.0, -10.0])))
        ),
    )
    return SimpleNamespace(
        num_envs=1,
        device="cpu",
        step_dt=DT,
        state=state,
        sim=sim,
        ground_height=lambda xy: torch.zeros(len(xy)),
    )


def test_gait_measures_on_crafted_steps():
    env = crafted_env()
    gait = GaitMetrics(env)
    counted = torch.tensor([True])
    # the foot is down, up for two steps, then lands sliding at (3, 4) m/s; the base pitches ±0.2 rad
    for contact, pitch in ((True, 0.2), (False, -0.2), (False, 0.2), (True, -0.2)):
        env.state.foot_contact = torch.tensor([[contact]])
        env.state.sensors["foot_vel"] = torch.tensor([[[3.0, 4.0, 0.0]]]) if contact else torch.zeros(1, 1, 3)
        env.state.base_quat = torch.tensor([[math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0]])
        gait.add(counted)
    summary = gait.summary(counted)
    # Air time counts from the last step in contact to the landing step: 3 steps of 0.02 s.
    assert math.isclose(summary["air_time_s"], 0.06, rel_tol=1e-5)
    assert math.isclose(summary["slip_m_s"], 5.0, rel_tol=1e-6)  # ‖(3, 4)‖ over the 2 contact steps
    assert math.isclose(summary["base_height_m"], 0.3, rel_tol=1e-6)
    assert math.isclose(summary["pitch_std_rad"], 0.2, rel_tol=1e-5)  # ±0.2 about a mean of 0
    assert summary["roll_std_rad"] < 1e-6
    assert math.isclose(summary["torque_rms_nm"], math.sqrt((9 + 16) / 2), rel_tol=1e-6)  # √(mean τ²)
    assert math.isclose(summary["power_w"], 7.0, rel_tol=1e-6)  # |3 · 1| + |4 · −1|
    # CoT = P / (m g v) = 7 / (10 · 10 · ‖(0.6, 0.8)‖)
    assert math.isclose(summary["cost_of_transport"], 0.07, rel_tol=1e-5)


def test_nothing_counted_gives_no_measure():
    env = crafted_env()
    gait = GaitMetrics(env)
    gait.add(torch.tensor([False]))
    assert all(math.isnan(value) for value in gait.summary(torch.tensor([True])).values())
