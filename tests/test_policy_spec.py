"""The PolicySpec of a task on its scene: hand-checked values, a JSON round trip, and the checks that
play and eval make of a checkpoint against the env."""

from __future__ import annotations

import dataclasses
import hashlib

import mujoco
import pytest

from locomotion.config import load_task
from locomotion.deploy import read_spec, spec_json
from locomotion.errors import UserInputError
from locomotion.policy_spec import check_fits, policy_spec

GO1_SIZES = [
    ("base_lin_vel", 3),
    ("base_ang_vel", 3),
    ("projected_gravity", 3),
    ("velocity_commands", 3),
    ("joint_pos", 12),
    ("joint_vel", 12),
    ("last_action", 12),
]


def test_the_go1_spec_holds_what_a_runtime_needs(go1_scene):
    spec = policy_spec(load_task("go1-flat"), go1_scene, GO1_SIZES, "ppo")
    assert spec.robot.name == "go1" and spec.robot.base_body == "trunk" and spec.robot.floor == "floor"
    assert spec.robot.mjcf_sha256 == hashlib.sha256(spec.robot.mjcf.encode()).hexdigest()
    thigh, calf = spec.joints[1], spec.joints[2]  # go1.toml: thigh 0.8 rad, calf -1.5 rad, 35.55 N·m
    assert (thigh.name, thigh.default_pos, thigh.kp, thigh.kd, thigh.effort_limit) == (
        "FR_thigh_joint",
        0.8,
        35.0,
        0.5,
        23.7,
    )
    assert (calf.default_pos, calf.effort_limit) == (-1.5, 35.55)
    assert (spec.actions.scale, spec.actions.clip, spec.actions.bound) == (0.25, None, None)
    control = spec.control
    assert (control.sim_dt, control.decimation, control.integrator) == (0.005, 4, "implicitfast")
    assert control.policy_dt == pytest.approx(0.02) and control.action_delay == (0, 0)
    obs = spec.observations
    assert obs.size == 3 * 4 + 12 * 3 and obs.history == 1 and obs.normalizer == "in_graph"
    by_name = {t.name: t for t in obs.terms}
    assert (by_name["base_ang_vel"].scale, by_name["joint_vel"].scale, by_name["joint_pos"].clip) == (
        0.25,
        0.05,
        100.0,
    )
    assert "q - default_pos" in by_name["joint_pos"].definition
    assert spec.commands.order == ("vx", "vy", "yaw_rate")
    assert len(spec.falls.contact_bodies) == 9 and spec.falls.max_tilt == 1.0
    assert spec.falls.min_base_height is None
    assert spec.start.qpos[7:] == (0.0, 0.8, -1.5) * 4 and spec.start.qpos[3:7] == (1.0, 0.0, 0.0, 0.0)
    assert len(spec.evaluation.commands) == 9 and spec.evaluation.warmup_s == 1.0
    model = mujoco.MjModel.from_xml_string(spec.robot.mjcf)
    assert model.nu == 12 and model.nq == len(spec.start.qpos)


def test_the_spec_survives_json(go1_scene):
    spec = policy_spec(load_task("go1-flat"), go1_scene, GO1_SIZES, "td3")
    assert spec.actions.bound == 2.0  # go1-flat's [algo.td3] action_bound
    assert read_spec(spec_json(spec)) == spec


def test_a_height_scan_keeps_its_parameters(go1_scene):
    task = load_task("go1-rough")
    spec = policy_spec(task, go1_scene, [*GO1_SIZES, ("height_scan", 187)], "ppo")
    scan = spec.observations.terms[-1]
    assert scan.params == {"size": (1.6, 1.0), "resolution": 0.1} and scan.clip == 1.0
    assert spec.observations.size == 48 + 187  # 17 x 11 points


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("observations.policy.terms.joint_vel.scale=0.1", "scales observations by"),
        ("observations.policy.history=2", "stacks observation frames 1, this task (go1-flat) 2"),
        ("sim.decimation=2", "runs every (s) 0.02, this task (go1-flat) 0.01"),
    ],
)
def test_a_checkpoint_that_does_not_fit_names_what_differs(go1_scene, override, message):
    trained = policy_spec(load_task("go1-flat"), go1_scene, GO1_SIZES, "ppo")
    changed = policy_spec(load_task("go1-flat", (override,)), go1_scene, GO1_SIZES, "ppo")
    with pytest.raises(UserInputError, match=message.replace("(", r"\(").replace(")", r"\)")):
        check_fits(trained, changed)
    check_fits(trained, trained)


def test_a_checkpoint_for_other_joints_does_not_fit(go1_scene, g1_scene):
    go1 = policy_spec(load_task("go1-flat"), go1_scene, GO1_SIZES, "ppo")
    g1 = policy_spec(load_task("g1-flat"), g1_scene, GO1_SIZES, "ppo")  # 12 leg joints too
    with pytest.raises(UserInputError, match=r"The checkpoint's policy \(go1-flat\) drives joints"):
        check_fits(go1, g1)


def test_a_checkpoint_whose_robot_stands_otherwise_does_not_fit(go1_scene):
    trained = policy_spec(load_task("go1-flat"), go1_scene, GO1_SIZES, "ppo")
    joints = (dataclasses.replace(trained.joints[0], default_pos=0.5), *trained.joints[1:])
    with pytest.raises(
        UserInputError,
        match=r"holds the default pose \[0\.0, 0\.8, -1\.5\]\.\.\., this task \(go1-flat\) \[0\.5, 0\.8",
    ):
        check_fits(trained, dataclasses.replace(trained, joints=joints))
