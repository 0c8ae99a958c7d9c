"""A Menagerie-style MJCF under its descriptor (tests/robots/quad): the project's <option>, ground-only
collision with opt-in pairs, the feet's condim, dropped meshes, and the one note that says what changed."""

from __future__ import annotations

import shutil
from pathlib import Path

import mujoco
import mujoco_warp as mjw
import numpy as np
import pytest

from locomotion.errors import UserInputError
from locomotion.robot import load_robot
from locomotion.sim.batched import buffer_sizes
from locomotion.sim.mjcf import robot_mjcf
from locomotion.sim.scene import build_scene
from tests.conftest import QUAD_DIR
from tests.test_robot import write_user_robot

# quad.xml after its mesh geoms go: a trunk box, and per leg a hip, thigh and calf capsule and a foot
# sphere (in the calf): 17 colliding geoms, C(17, 2) = 136 pairs. MuJoCo never lets a body's geoms
# collide with each other (4 calf pairs) or with its parent's (4 trunk-hip, 4 hip-thigh, 4 · 2
# thigh-calf), which leaves 136 - 20 = 116 pairs that the file's contype = conaffinity = 1 let collide.
QUAD_SELF_PAIRS = 116


def quad(tmp_path: Path, settings: str = "", keep_meshes: bool = False) -> Path:
    """A copy of the quad whose descriptor gets `settings` (top-level TOML lines)."""
    shutil.copy(QUAD_DIR / "quad.xml", tmp_path / "quad.xml")
    text = (QUAD_DIR / "quad.toml").read_text()
    if keep_meshes:
        text = text.replace('visual_meshes = "drop"', "")
    path = tmp_path / "quad.toml"
    path.write_text(text.replace("\n[default_pose]", f"{settings}\n\n[default_pose]"))
    return path


def notes(capsys) -> list[str]:
    return [line for line in capsys.readouterr().err.splitlines() if line.startswith("note:")]


def robot_geoms(model: mujoco.MjModel) -> list[int]:
    return [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0]


def test_the_projects_option_replaces_the_files_and_one_note_says_what_changed(tmp_path, capsys):
    path = quad(tmp_path)
    opt = build_scene(load_robot(path), dt=0.004).model.opt
    assert (opt.cone, opt.impratio) == (mujoco.mjtCone.mjCONE_PYRAMIDAL, 1.0)
    assert (opt.integrator, opt.timestep) == (mujoco.mjtIntegrator.mjINT_IMPLICITFAST, 0.004)
    (line,) = notes(capsys)
    assert line.startswith(f"note: {path} changes its MJCF's physics: ")
    assert "<option> replaced (impratio 100 -> 1, cone elliptic -> pyramidal;" in line
    assert 'visual_meshes = "drop" removed 13 mesh geoms (13 of them colliding) and 4 meshes' in line
    assert f"self-collision off ({QUAD_SELF_PAIRS} geom pairs of the robot no longer collide" in line
    assert "foot condim 6 -> 3" in line
    build_scene(load_robot(path))
    assert notes(capsys) == []  # once per process


def test_the_note_names_the_integrator_and_timestep_the_file_set(tmp_path, capsys):
    path = write_user_robot(tmp_path)
    mjcf = tmp_path / "biped.xml"
    mjcf.write_text(
        mjcf.read_text().replace("<worldbody>", '<option timestep="0.002" integrator="RK4"/><worldbody>')
    )
    build_scene(load_robot(path))
    (line,) = notes(capsys)
    assert "<option> replaced (timestep 0.002 -> 0.005, integrator rk4 -> implicitfast;" in line


def test_option_keep_keeps_the_files_but_its_timestep(tmp_path, capsys):
    opt = build_scene(load_robot(quad(tmp_path, 'option = "keep"'))).model.opt
    assert (opt.cone, opt.impratio) == (mujoco.mjtCone.mjCONE_ELLIPTIC, 100.0)
    assert (opt.integrator, opt.timestep) == (mujoco.mjtIntegrator.mjINT_EULER, 0.005)
    assert "<option>" not in notes(capsys)[0]


def test_without_self_collision_the_robot_collides_with_the_ground_only(quad_scene):
    model = quad_scene.model
    geoms = [g for g in robot_geoms(model) if model.geom_contype[g] or model.geom_conaffinity[g]]
    assert len(geoms) == 17
    for a in geoms:
        assert (model.geom_contype[a], model.geom_conaffinity[a]) == (0, 1)  # the floor: contype 1
    floor = model.geom("floor").id
    assert (model.geom_contype[floor], model.geom_conaffinity[floor]) == (1, 0)
    assert model.npair == 0


def test_self_collision_true_keeps_the_files_contype_and_conaffinity(tmp_path, capsys):
    model = build_scene(load_robot(quad(tmp_path, "self_collision = true"))).model
    assert all(model.geom_contype[g] == model.geom_conaffinity[g] == 1 for g in robot_geoms(model))
    assert "self-collision" not in notes(capsys)[0]


def test_collision_pairs_opt_two_bodies_back_in(tmp_path):
    model = build_scene(load_robot(quad(tmp_path, 'collision_pairs = [["FR_calf", "FL_calf"]]'))).model
    # each calf has 2 colliding geoms, its capsule (unnamed in the file, so named now) and its foot
    assert model.npair == 4
    pairs = {
        (model.geom(model.pair_geom1[p]).name, model.geom(model.pair_geom2[p]).name): p
        for p in range(model.npair)
    }
    assert set(pairs) == {
        ("FR_calf_geom0", "FL_calf_geom0"),
        ("FR_calf_geom0", "FL"),
        ("FR", "FL_calf_geom0"),
        ("FR", "FL"),
    }
    shins, feet, shin_foot = (
        pairs[k] for k in [("FR_calf_geom0", "FL_calf_geom0"), ("FR", "FL"), ("FR", "FL_calf_geom0")]
    )
    # the larger condim of the two geoms: capsules 1 (the file's class), feet 3 (foot_condim)
    assert list(model.pair_dim[[shins, feet, shin_foot]]) == [1, 3, 3]
    # and the larger friction: capsules (0.6, 0.005, 0.0001), feet (0.8, 0.02, 0.01)
    np.testing.assert_allclose(model.pair_friction[shins], [0.6, 0.6, 0.005, 0.0001, 0.0001])
    np.testing.assert_allclose(model.pair_friction[shin_foot], [0.8, 0.8, 0.02, 0.01, 0.01])


def test_collision_pairs_need_self_collision_off(tmp_path):
    path = quad(tmp_path, 'self_collision = true\ncollision_pairs = [["FR_calf", "FL_calf"]]')
    with pytest.raises(
        UserInputError, match=r"collision_pairs opt pairs back in when self_collision = false"
    ):
        build_scene(load_robot(path))


def test_explicit_pairs_count_in_the_contact_buffers():
    spec = mujoco.MjSpec.from_string(
        """<mujoco><worldbody><geom type="plane" size="1 1 1" contype="1" conaffinity="0"/>
        <body><freejoint/><geom type="capsule" size="0.1 0.2" contype="0" conaffinity="1"/></body>
        <body pos="1 0 0"><freejoint/><geom type="capsule" size="0.1 0.2" contype="0" conaffinity="1"/>
        </body></worldbody></mujoco>"""
    )
    alone = spec.compile()
    spec.geoms[1].name, spec.geoms[2].name = "a", "b"
    spec.add_pair(geomname1="a", geomname2="b", condim=4)
    paired = spec.compile()
    # plane-capsule: 2 contacts each, condim 3: 2 · 2 (3 - 1) = 8 rows; the capsule pair: 2 contacts of
    # condim 4, 2 · 2 (4 - 1) = 12 rows; each free joint is unlimited
    assert buffer_sizes(alone, mjw.put_model(alone)) == (4, 16)
    assert buffer_sizes(paired, mjw.put_model(paired)) == (6, 28)


def test_foot_condim_sets_the_foot_geoms(tmp_path, quad_scene):
    model = quad_scene.model
    assert [model.geom_condim[model.geom(f).id] for f in ("FR", "FL", "RR", "RL")] == [3, 3, 3, 3]
    assert model.geom_condim[model.geom("FR").id - 1] == 1  # the calf capsule keeps the file's
    six = build_scene(load_robot(quad(tmp_path, "foot_condim = 6"))).model
    assert six.geom_condim[six.geom("FR").id] == 6


def test_dropped_meshes_leave_the_primitives_and_the_mass(quad_scene):
    model = quad_scene.model
    assert model.nmesh == 0 and mujoco.mjtGeom.mjGEOM_MESH not in model.geom_type
    # explicit inertials: trunk 5.204 kg, each leg 0.68 + 1.01 + 0.2 kg
    assert model.body_mass.sum() == pytest.approx(5.204 + 4 * (0.68 + 1.01 + 0.2))


def test_the_bundled_robots_keep_their_physics_without_a_note(capsys):
    for name in ("go1", "g1"):
        robot_mjcf(load_robot(name), 0.005)
    assert notes(capsys) == []
