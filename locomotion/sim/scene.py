"""Build a simulation scene from a robot descriptor: robot + ground + PD actuators + sensors.

The robot's MJCF comes through `locomotion.sim.mjcf` (names checked, the descriptor's physics
settings applied); feet and contact parts are bodies, geoms or sites (`locomotion.sim.parts`). The
sensors on them come from one table, `locomotion.sim.sensors.SENSORS`.

The scene is compiled once on the host (C MuJoCo). `BatchedSim` copies it to the device for N worlds,
and the viewer and the rollout files rebuild it from `Scene.xml`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np

from locomotion.robot import JointTable, RobotDescriptor, joint_table
from locomotion.sim.mjcf import compile_spec, robot_mjcf
from locomotion.sim.parts import Part
from locomotion.sim.sensors import PartGroup, SensorBlock, add_sensors, sensor_blocks
from locomotion.terrain.grid import Terrain

GROUND = "floor"  # name of the ground geom (plane or heightfield); contact sensors refer to it
SPAWN_CLEARANCE = 0.002  # m between the lowest robot point and the ground at the home pose


@dataclass(frozen=True)
class Scene:
    """A compiled scene and the indices that the simulator and env need."""

    model: mujoco.MjModel
    robot: RobotDescriptor
    joints: JointTable
    joint_qpos_adr: np.ndarray  # [nj] into qpos
    joint_dof_adr: np.ndarray  # [nj] into qvel
    home_qpos: np.ndarray  # [nq] default pose standing on the ground
    base_body: int
    feet: tuple[Part, ...]  # the descriptor's feet, each a body, geom or site
    sensors: Mapping[str, SensorBlock]  # by `SENSORS` row name: where each block lies in sensordata
    xml: str  # the scene as MJCF text; a heightfield's elevation is left out (see `compile_xml`)
    terrain: Terrain | None = None


def build_scene(robot: RobotDescriptor, dt: float = 0.005, terrain: Terrain | None = None) -> Scene:
    """Compile the robot on the ground (a plane, or `terrain`'s heightfield) with one position
    actuator per descriptor joint."""
    mjcf = robot_mjcf(robot, dt)
    spec = mjcf.spec
    table = joint_table(robot)
    ground = {"contype": 1, "conaffinity": 0, "friction": [1.0, 0.005, 0.0001], "rgba": [0.45, 0.5, 0.55, 1]}
    if terrain is None:
        spec.worldbody.add_geom(name=GROUND, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05], **ground)
    else:
        _add_heightfield(spec, terrain, ground)
    _add_pd_actuators(spec, table)
    parts: dict[PartGroup, tuple[Part, ...]] = {
        "feet": mjcf.feet,
        "fall_bodies": mjcf.falls,
        "undesired_contact_bodies": mjcf.undesired,
    }
    add_sensors(spec, parts, GROUND)

    model = compile_spec(spec, robot)
    home = _home_qpos(model, robot, table)
    spec.add_key(name="home", qpos=home, ctrl=table.default_pos)
    model = compile_spec(spec, robot)
    for hfield in spec.hfields:  # megabytes of elevation stay out of the text; `compile_xml` puts them back
        hfield.nrow, hfield.ncol, hfield.userdata = 2, 2, [0.0] * 4
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(model.njnt)]
    joint_ids = [names.index(j) for j in robot.joints]
    return Scene(
        model=model,
        robot=robot,
        joints=table,
        joint_qpos_adr=model.jnt_qposadr[joint_ids].copy(),
        joint_dof_adr=model.jnt_dofadr[joint_ids].copy(),
        home_qpos=home,
        base_body=model.body(robot.base_body).id,
        feet=mjcf.feet,
        sensors=sensor_blocks(model, parts),
        xml=spec.to_xml(),
        terrain=terrain,
    )


def _add_heightfield(spec: mujoco.MjSpec, terrain: Terrain, ground: dict) -> None:
    """The terrain as one MuJoCo heightfield: elevation is stored normalized, z = z₀ + data · (max − min)."""
    rows, cols = terrain.heights.shape
    low, high = float(terrain.heights.min()), float(terrain.heights.max())
    half_x, half_y = (cols - 1) * terrain.resolution / 2, (rows - 1) * terrain.resolution / 2
    spec.add_hfield(
        name="terrain",
        nrow=rows,
        ncol=cols,
        size=[half_x, half_y, max(high - low, 1e-3), 1.0],
        userdata=normalized_heights(terrain.heights).ravel().tolist(),
    )
    center = (terrain.origin[0] + half_x, terrain.origin[1] + half_y, low)
    spec.worldbody.add_geom(
        name=GROUND, type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="terrain", pos=center, **ground
    )


def normalized_heights(heights: np.ndarray) -> np.ndarray:
    """Heights normalized to [0, 1], as MuJoCo stores a heightfield (row 0 at the lowest y)."""
    low, high = heights.min(), heights.max()
    return (heights - low) / max(high - low, 1e-3)


def compile_xml(xml: str, terrain_heights: np.ndarray | None = None) -> mujoco.MjModel:
    """Rebuild a scene's model from `Scene.xml`, restoring its heightfield from `terrain_heights`."""
    return scene_spec(xml, terrain_heights).compile()


def scene_spec(xml: str, terrain_heights: np.ndarray | None = None) -> mujoco.MjSpec:
    """The spec of `compile_xml`, to edit before compiling."""
    spec = mujoco.MjSpec.from_string(xml)
    for hfield in spec.hfields:
        if terrain_heights is None:
            raise ValueError("this scene has a heightfield: pass its terrain_heights")
        hfield.nrow, hfield.ncol = terrain_heights.shape
        hfield.userdata = normalized_heights(terrain_heights).ravel().tolist()
    return spec


def _add_pd_actuators(spec: mujoco.MjSpec, table: JointTable) -> None:
    """τ = clip(kp (q* − q) − kd q̇, −τmax, τmax), with ctrl holding the target q*.

    MuJoCo position actuators rather than a torque kernel: C MuJoCo runs the identical model (the
    physics tests compare against it), per-world gains are batched model fields, and implicitfast
    treats kd implicitly.
    """
    for name, kp, kd, effort in zip(table.names, table.kp, table.kd, table.effort_limit, strict=True):
        spec.add_actuator(
            name=name,
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            gainprm=[kp] + [0] * 9,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            biasprm=[0, -kp, -kd] + [0] * 7,
            forcelimited=True,
            forcerange=[-effort, effort],
        )


def _home_qpos(model: mujoco.MjModel, robot: RobotDescriptor, table: JointTable) -> np.ndarray:
    """The default pose, with the base raised so that the lowest colliding geom clears the ground."""
    data = mujoco.MjData(model)
    qpos = model.qpos0.copy()
    base_joint = next(j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE)
    adr = model.jnt_qposadr[base_joint]
    qpos[adr : adr + 7] = [0, 0, 0, 1, 0, 0, 0]
    for name, q in zip(robot.joints, table.default_pos, strict=True):
        qpos[model.jnt_qposadr[model.joint(name).id]] = q
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    colliding = [g for g in range(model.ngeom) if model.geom_conaffinity[g] or model.geom_contype[g]]
    robot_geoms = [g for g in colliding if model.geom_bodyid[g] != 0]
    lowest = min(geom_z_extent(model, data, g)[0] for g in robot_geoms)
    qpos[adr + 2] = -lowest + SPAWN_CLEARANCE
    return qpos


def geom_z_extent(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> tuple[float, float]:
    """Lowest and highest world z of a geom, exact for primitives (from its pose and size)."""
    z, rot, size = data.geom_xpos[geom][2], data.geom_xmat[geom].reshape(3, 3), model.geom_size[geom]
    kind = model.geom_type[geom]
    up = rot[2]  # world z of each local axis
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        half = size[0]
    elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        half = abs(up[2]) * size[1] + size[0]
    elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        half = abs(up[2]) * size[1] + size[0] * np.sqrt(max(0.0, 1 - up[2] ** 2))
    elif kind == mujoco.mjtGeom.mjGEOM_BOX:
        half = float(np.abs(up) @ size)
    elif kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        half = float(np.sqrt(np.sum((up * size) ** 2)))
    else:  # meshes and others: the bounding box in the geom frame
        center, box = model.geom_aabb[geom][:3], model.geom_aabb[geom][3:]
        z = z + up @ center
        half = float(np.abs(up) @ box)
    return float(z - half), float(z + half)
