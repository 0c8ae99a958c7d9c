"""Robot descriptors: loading, pattern resolution, and the errors a user sees."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from locomotion.cli import main
from locomotion.errors import UserInputError
from locomotion.robot import bundled_robots, joint_table, load_robot, match_patterns
from locomotion.sim.scene import build_scene
from tests.conftest import QUAD_DIR

# A robot of the user's own, written the way MuJoCo Menagerie writes models: its own motors, a
# keyframe sized for them, and self-collision left on (which the scene turns off).
USER_MJCF = """
<mujoco model="biped">
  <worldbody>
    <body name="torso" pos="0 0 0.6">
      <freejoint/>
      <geom type="box" size="0.1 0.15 0.1" mass="8"/>
      <body name="left_leg" pos="0 0.1 -0.1">
        <joint name="left_hip" axis="0 1 0" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.03" mass="1"/>
        <body name="left_foot" pos="0 0 -0.42"><geom type="sphere" size="0.03" mass="0.1"/></body>
      </body>
      <body name="right_leg" pos="0 -0.1 -0.1">
        <joint name="right_hip" axis="0 1 0" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.4" size="0.03" mass="1"/>
        <body name="right_foot" pos="0 0 -0.42"><geom type="sphere" size="0.03" mass="0.1"/></body>
      </body>
    </body>
  </worldbody>
  <actuator><motor joint="left_hip"/><motor joint="right_hip"/></actuator>
  <keyframe><key name="stand" qpos="0 0 0.6 1 0 0 0 0 0" ctrl="0 0"/></keyframe>
</mujoco>
"""

USER_DESCRIPTOR = """
name = "biped"
mjcf = "{mjcf}"
base_body = "torso"
joints = ["left_hip", "right_hip"]
feet = ["left_foot", "right_foot"]
fall_bodies = ["torso"]
action_scale = 0.5

[default_pose]
".*_hip" = 0.1

[actuators.hips]
joints = ".*_hip"
kp = 50.0
kd = 1.0
effort_limit = 30.0
velocity_limit = 10.0
"""


def write_user_robot(
    tmp_path: Path, descriptor: str = USER_DESCRIPTOR, mjcf: str = "biped.xml", name: str = "biped"
) -> Path:
    (tmp_path / "biped.xml").write_text(USER_MJCF)
    path = tmp_path / f"{name}.toml"
    path.write_text(descriptor.format(mjcf=mjcf))
    return path


def test_bundled_robots_are_listed():
    assert {"go1", "g1"} <= set(bundled_robots())


def test_a_users_own_robot_builds_with_our_actuators(tmp_path):
    scene = build_scene(load_robot(write_user_robot(tmp_path)))
    model = scene.model
    assert model.nu == 2  # the file's motors were replaced by PD position actuators
    np.testing.assert_allclose(model.actuator_gainprm[:, 0], [50, 50])
    np.testing.assert_allclose(model.actuator_biasprm[:, :3], [[0, -50, -1]] * 2)
    np.testing.assert_allclose(model.actuator_forcerange, [[-30, 30]] * 2)
    np.testing.assert_allclose(scene.joints.default_pos, [0.1, 0.1])
    assert model.nkey == 1 and model.key("home").id == 0


def test_patterns_resolve_in_joint_order(go1_scene):
    table = joint_table(go1_scene.robot)
    assert table.names[:3] == ("FR_hip_joint", "FR_thigh_joint", "FR_calf_joint")
    np.testing.assert_allclose(table.default_pos[:3], [0.0, 0.8, -1.5])
    np.testing.assert_allclose(table.effort_limit[:3], [23.7, 23.7, 35.55])


def test_a_joint_matched_twice_is_an_error():
    with pytest.raises(UserInputError, match=r"'a_hip' matches several patterns"):
        match_patterns({"a_.*": 1, ".*_hip": 2}, ["a_hip"], "default_pose")


def test_a_pattern_matching_nothing_is_an_error():
    with pytest.raises(UserInputError, match=r"pattern 'knee' matches no joint"):
        match_patterns({"hip": 1, "knee": 2}, ["hip"], "default_pose")


def test_unknown_robot_lists_the_bundled_ones():
    with pytest.raises(UserInputError, match=r"Unknown robot 'go2'.*Did you mean 'go1'.*\['g1', 'go1'\]"):
        load_robot("go2")


def test_missing_joint_lists_the_valid_joints(tmp_path):
    path = write_user_robot(tmp_path, USER_DESCRIPTOR.replace('"right_hip"]', '"right_knee"]'))
    with pytest.raises(UserInputError, match=re.escape("Unknown joint 'right_knee'.")) as error:
        build_scene(load_robot(path))
    assert "['left_hip', 'right_hip']" in str(error.value)


def test_missing_body_lists_the_valid_bodies(tmp_path):
    path = write_user_robot(tmp_path, USER_DESCRIPTOR.replace('base_body = "torso"', 'base_body = "pelvis"'))
    with pytest.raises(UserInputError) as error:
        build_scene(load_robot(path))
    bodies = ["left_foot", "left_leg", "right_foot", "right_leg", "torso"]  # and not the world
    assert str(error.value) == f"{path}: base_body: Unknown body 'pelvis'. Valid bodies are: {bodies}"


def test_velocity_limit_is_optional(tmp_path):
    path = write_user_robot(tmp_path, USER_DESCRIPTOR.replace("velocity_limit = 10.0\n", ""))
    assert load_robot(path).actuators["hips"].velocity_limit is None
    assert load_robot(write_user_robot(tmp_path, name="b")).actuators["hips"].velocity_limit == 10.0


def test_wrong_type_names_the_key(tmp_path):
    path = write_user_robot(tmp_path, USER_DESCRIPTOR.replace("kp = 50.0", 'kp = "stiff"'))
    with pytest.raises(UserInputError, match=r"actuators.hips.kp: expected a number, got 'stiff'"):
        load_robot(path)


def _quad(tmp_path: Path, descriptor=lambda text: text, mjcf=lambda text: text) -> Path:
    """A copy of tests/robots/quad, its descriptor and MJCF edited."""
    (tmp_path / "quad.xml").write_text(mjcf((QUAD_DIR / "quad.xml").read_text()))
    path = tmp_path / "quad.toml"
    path.write_text(descriptor((QUAD_DIR / "quad.toml").read_text()))
    return path


# Every error a descriptor or its MJCF can give is one line naming the file, exit code 2.
ROBOT_ERRORS = [
    (
        "missing key",
        lambda tmp: write_user_robot(tmp, USER_DESCRIPTOR.replace('feet = ["left_foot", "right_foot"]', "")),
        "{robot}: Missing key 'feet'",
    ),
    (
        "unknown foot",
        lambda tmp: write_user_robot(tmp, USER_DESCRIPTOR.replace('"left_foot", "right_foot"', '"left_fot"')),
        "{robot}: feet: unknown body, geom or site 'left_fot'. Did you mean 'left_foot'? Valid bodies are: "
        "['left_foot', 'left_leg', 'right_foot', 'right_leg', 'torso']; geoms: []; sites: []",
    ),
    (
        "missing mesh file",
        lambda tmp: _quad(tmp, descriptor=lambda t: t.replace('visual_meshes = "drop"', "")),
        "{robot}: the mesh file {dir}/assets/trunk.stl of quad.xml is missing: copy the robot's mesh files "
        'there, or set visual_meshes = "drop" in quad.toml to simulate and draw it without its meshes',
    ),
    (
        "MJCF that does not compile",
        lambda tmp: _quad(tmp, mjcf=lambda t: t.replace('mass="5.204"', 'mass="-1"')),
        "{robot}: cannot compile {dir}/quad.xml: mass and inertia of moving bodies must be larger than "
        "mjMINVAL (Element name 'trunk', id 1, line 50)",
    ),
    (
        "MJCF that does not load",
        lambda tmp: _quad(tmp, mjcf=lambda t: t.replace("</worldbody>", "")),
        "{robot}: cannot read its MJCF {dir}/quad.xml: XML parse error",
    ),
    (
        "fall body holding a foot",
        lambda tmp: _quad(
            tmp, descriptor=lambda t: t.replace('fall_bodies = ["trunk",', 'fall_bodies = ["FR_calf",')
        ),
        "{robot}: fall_bodies: body 'FR_calf' holds foot geom 'FR', so every step would count as its contact",
    ),
]


@pytest.mark.parametrize(("case", "make", "message"), ROBOT_ERRORS, ids=[c[0] for c in ROBOT_ERRORS])
def test_a_bad_robot_is_one_line_naming_its_file(tmp_path, capsys, case, make, message):
    robot = make(tmp_path)
    assert main(["bench", "--robot", str(robot), "--device", "cpu", "--num-envs", "1"]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if line.startswith("locomotion bench:")]
    assert len(errors) == 1, errors
    assert errors[0].startswith(f"locomotion bench: error: {message.format(robot=robot, dir=tmp_path)}")


CLI_ERRORS = [
    ("unknown robot", ["--robot", "spot"], "Unknown robot 'spot'"),
    ("bad key", ["--robot", "{bad_key}"], "Unknown key 'fall_body'. Did you mean 'fall_bodies'?"),
    ("missing MJCF", ["--robot", "{missing_mjcf}"], "b.toml: MJCF file not found"),
    ("bad TOML", ["--robot", "{bad_toml}"], "Bad TOML in"),
]


@pytest.mark.parametrize(("case", "args", "message"), CLI_ERRORS, ids=[c[0] for c in CLI_ERRORS])
def test_cli_reports_bad_robots_on_one_line(tmp_path, case, args, message):
    files = {
        "bad_key": write_user_robot(tmp_path, USER_DESCRIPTOR.replace("fall_bodies", "fall_body"), name="a"),
        "missing_mjcf": write_user_robot(tmp_path, mjcf="nowhere.xml", name="b"),
        "bad_toml": tmp_path / "broken.toml",
    }
    files["bad_toml"].write_text("name = [unclosed\n")
    argv = [a.format(**files) for a in args]
    result = subprocess.run(
        [sys.executable, "-m", "locomotion", "bench", *argv, "--device", "cpu", "--num-envs", "1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    errors = [line for line in result.stderr.splitlines() if line.startswith("locomotion bench: error:")]
    assert len(errors) == 1 and message in errors[0], result.stderr
    assert "Traceback" not in result.stderr
