"""MuJoCo geoms as viser meshes: R robots of one scene, posed from their bodies' world poses.

Each primitive geom is an instance of a unit mesh (box, sphere or cylinder, all spanning [-1, 1]³)
with a per-axis scale; a capsule is a cylinder and two spheres. One batched mesh per unit mesh draws
every robot's geoms of that kind, so a frame is a few messages however many robots there are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
import torch
import trimesh
import viser

from locomotion.errors import UserInputError
from locomotion.rollout import Frame
from locomotion.rotations import rotate
from locomotion.sim.scene import GROUND
from locomotion.sim.sensors import sensor_name

VISIBLE_GROUPS = (0, 1, 2)  # the geom groups MuJoCo's own viewer shows by default
CONTACT_RGB = (230, 60, 40)
CONTACT_RADIUS = 0.035  # m: a foot touching the ground gets a marker this size, others none
MAX_TERRAIN_VERTICES = 250_000

_G = mujoco.mjtGeom
_PRIMITIVES = {
    int(t)
    for t in (_G.mjGEOM_SPHERE, _G.mjGEOM_ELLIPSOID, _G.mjGEOM_BOX, _G.mjGEOM_CYLINDER, _G.mjGEOM_CAPSULE)
}
UNIT_MESHES = {  # name -> the unit shape, as a trimesh (vertices [V, 3], faces [F, 3])
    "box": trimesh.creation.box(extents=(2.0, 2.0, 2.0)),
    "sphere": trimesh.creation.icosphere(subdivisions=2, radius=1.0),
    "cylinder": trimesh.creation.cylinder(radius=1.0, height=2.0, sections=24),
}


@dataclass(frozen=True)
class Parts:
    """Instances of one unit mesh, each fixed to a body: a geom, or a piece of a capsule."""

    geom: np.ndarray  # [P] the geom each part draws
    body: np.ndarray  # [P] the body it is fixed to
    pos: np.ndarray  # [P, 3] in the body frame
    quat: np.ndarray  # [P, 4] in the body frame, w x y z
    scale: np.ndarray  # [P, 3] of the unit mesh
    rgb: np.ndarray  # [P, 3] uint8


def robot_parts(model: mujoco.MjModel) -> dict[str, Parts]:
    """The geoms that draw every body but the world, grouped by the unit mesh that draws them.

    A body is drawn by its visible primitive geoms (groups 0-2, not transparent); a body without any,
    e.g. one whose visual meshes a descriptor dropped (`visual_meshes = "drop"`) or whose visuals are
    meshes, by its colliding primitive geoms, whatever their group. A body that has only meshes to
    show is refused, naming one."""
    pieces: dict[str, list[tuple]] = {kind: [] for kind in UNIT_MESHES}  # rows of Parts' fields
    for geom in _drawn_geoms(model):
        rgba = _geom_rgba(model, geom)
        rgb = (255 * rgba[:3]).astype(np.uint8)
        quat = model.geom_quat[geom]
        for kind, offset, scale in _unit_pieces(model, geom):
            shift = np.zeros(3)
            mujoco.mju_rotVecQuat(shift, np.asarray(offset, dtype=np.float64), quat)
            pieces[kind].append(
                (geom, model.geom_bodyid[geom], model.geom_pos[geom] + shift, quat, scale, rgb)
            )
    return {kind: _stack(found) for kind, found in pieces.items() if found}


def _drawn_geoms(model: mujoco.MjModel) -> list[int]:
    drawn = []
    for body in range(1, model.nbody):
        geoms = [int(g) for g in np.flatnonzero(model.geom_bodyid == body)]
        primitive = [g for g in geoms if int(model.geom_type[g]) in _PRIMITIVES]
        visible = [
            g for g in primitive if model.geom_group[g] in VISIBLE_GROUPS and _geom_rgba(model, g)[3] > 0
        ]
        touching = [g for g in primitive if model.geom_contype[g] or model.geom_conaffinity[g]]
        meshes = [g for g in geoms if g not in primitive and model.geom_group[g] in VISIBLE_GROUPS]
        if not visible and not touching and meshes:
            _unit_pieces(model, int(meshes[0]))  # refuses it, by name
        drawn += visible or touching
    return drawn


def _stack(pieces: list[tuple]) -> Parts:
    geom, body, pos, quat, scale, rgb = zip(*pieces, strict=True)
    return Parts(
        geom=np.array(geom),
        body=np.array(body),
        pos=np.array(pos, np.float32),
        quat=np.array(quat, np.float32),
        scale=np.array(scale, np.float32),
        rgb=np.array(rgb, np.uint8),
    )


def _unit_pieces(model: mujoco.MjModel, geom: int) -> list[tuple[str, tuple[float, ...], np.ndarray]]:
    """A geom as (unit mesh, offset in the geom frame, scale) pieces."""
    kind, size = model.geom_type[geom], model.geom_size[geom]
    radius = size[0]
    ball = np.array([radius, radius, radius])
    if kind == _G.mjGEOM_SPHERE:
        return [("sphere", (0, 0, 0), ball)]
    if kind == _G.mjGEOM_ELLIPSOID:
        return [("sphere", (0, 0, 0), size.copy())]
    if kind == _G.mjGEOM_BOX:
        return [("box", (0, 0, 0), size.copy())]
    tube = np.array([radius, radius, size[1]])  # MuJoCo sizes cylinders and capsules by half-length
    if kind == _G.mjGEOM_CYLINDER:
        return [("cylinder", (0, 0, 0), tube)]
    if kind == _G.mjGEOM_CAPSULE:
        half = size[1]
        return [
            ("cylinder", (0, 0, 0), tube),
            ("sphere", (0, 0, half), ball),
            ("sphere", (0, 0, -half), ball),
        ]
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom) or f"#{geom}"
    raise UserInputError(
        f"The viewer draws primitive geoms (box, sphere, capsule, cylinder, ellipsoid); geom {name!r} is a "
        f"{mujoco.mjtGeom(kind).name.removeprefix('mjGEOM_').lower()}, and its body has no primitive to "
        'draw instead (a descriptor\'s visual_meshes = "drop" removes mesh geoms)'
    )


def _geom_rgba(model: mujoco.MjModel, geom: int) -> np.ndarray:
    """The colour MuJoCo draws: the material's when the geom has one."""
    material = model.geom_matid[geom]
    return model.mat_rgba[material] if material >= 0 else model.geom_rgba[geom]


def foot_anchors(model: mujoco.MjModel, foot_names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Per foot, the body its marker is fixed to [F] and the marker's place in that body's frame
    [F, 3]: a geom's or site's centre, a body's origin. The scene's `foot_pos/<name>` sensor says
    which the foot is (a descriptor's feet are bodies, geoms or sites)."""
    bodies, offsets = [], []
    for name in foot_names:
        sensor = sensor_name("foot_pos", name)
        sensor_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, sensor)
        if sensor_id < 0:
            raise UserInputError(f"The scene has no sensor {sensor} for its foot {name!r}")
        kind, obj = model.sensor_objtype[sensor_id], model.sensor_objid[sensor_id]
        if kind == mujoco.mjtObj.mjOBJ_GEOM:
            bodies.append(model.geom_bodyid[obj])
            offsets.append(model.geom_pos[obj])
        elif kind == mujoco.mjtObj.mjOBJ_SITE:
            bodies.append(model.site_bodyid[obj])
            offsets.append(model.site_pos[obj])
        else:
            bodies.append(obj)
            offsets.append(np.zeros(3))
    return np.array(bodies, dtype=int), np.array(offsets, dtype=np.float32).reshape(-1, 3)


def part_poses(parts: Parts, body_pos: np.ndarray, body_quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World poses of every robot's parts from body poses [R, B, 3] and [R, B, 4].

    Returns positions [R·P, 3] and orientations [R·P, 4] (w, x, y, z), robot-major.
    """
    pos = torch.from_numpy(body_pos[:, parts.body])  # [R, P, 3]
    quat = torch.from_numpy(body_quat[:, parts.body])  # [R, P, 4]
    local_pos = torch.from_numpy(parts.pos).expand_as(pos)
    local_quat = torch.from_numpy(parts.quat).expand_as(quat)
    world_pos = pos + rotate(quat, local_pos)
    world_quat = _quat_mul(quat, local_quat)
    return world_pos.reshape(-1, 3).numpy(), world_quat.reshape(-1, 4).numpy()


def _quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """a ⊗ b for quaternions [..., 4] (w, x, y, z): the rotation b, then a."""
    aw, av, bw, bv = a[..., :1], a[..., 1:], b[..., :1], b[..., 1:]
    # (aw bw − av·bv,  aw bv + bw av + av × bv)
    w = aw * bw - (av * bv).sum(-1, keepdim=True)
    return torch.cat([w, aw * bv + bw * av + torch.cross(av, bv, dim=-1)], dim=-1)


def base_body(model: mujoco.MjModel) -> int:
    """The body that carries the free joint."""
    free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
    return int(model.jnt_bodyid[free[0]])


def robot_size(model: mujoco.MjModel) -> float:
    """Radius (m) of a sphere about the base that holds the robot at its rest pose.

    Not `model.stat.extent`, which a terrain's heightfield dominates."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    robot = model.geom_bodyid != 0
    reach = (
        np.linalg.norm(data.geom_xpos[robot] - data.xpos[base_body(model)], axis=1) + model.geom_rbound[robot]
    )
    return float(reach.max())


def floor_is_flat(model: mujoco.MjModel) -> bool:
    return model.geom_type[model.geom(GROUND).id] == _G.mjGEOM_PLANE


def robot_offsets(model: mujoco.MjModel, count: int) -> np.ndarray:
    """Display offsets [count, 3] m of the robots of one scene.

    Every env of a flat task starts at the origin of its own world, so the viewer spreads them on a
    grid, 3.2 robot sizes apart. On terrain the envs already stand apart, on one shared heightfield.
    """
    if not floor_is_flat(model):
        return np.zeros((count, 3), np.float32)
    spacing = 3.2 * robot_size(model)
    cols = math.ceil(math.sqrt(count))
    i = np.arange(count)
    xy = np.stack([-(i // cols), i % cols], axis=1) * spacing
    xy = xy - (xy.min(0) + xy.max(0)) / 2
    return np.concatenate([xy, np.zeros((count, 1))], axis=1).astype(np.float32)


def heightfield_mesh(heights: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vertices [rows·cols, 3] and faces [2 (rows−1)(cols−1), 3] of heights [rows, cols] m sampled at
    x [cols] and y [rows]: rows along y, columns along x, as MuJoCo lays out a heightfield."""
    rows, cols = heights.shape
    grid_x, grid_y = np.meshgrid(x, y)
    vertices = np.stack([grid_x, grid_y, heights], axis=-1).reshape(-1, 3).astype(np.float32)
    corner = (np.arange(rows - 1)[:, None] * cols + np.arange(cols - 1)[None, :]).reshape(-1)
    right, up = corner + 1, corner + cols
    # Two counter-clockwise triangles (seen from above) per cell.
    faces = np.concatenate([np.stack([corner, right, up + 1], 1), np.stack([corner, up + 1, up], 1)])
    return vertices, faces.astype(np.uint32)


def add_floor(scene: viser.SceneApi, name: str, model: mujoco.MjModel, position: np.ndarray) -> None:
    """Draw the scene's ground geom at `position` [3]: an endless grid for a plane, a mesh for a
    heightfield (from the model's own elevation: build the model with `compile_xml` to restore it)."""
    floor = model.geom(GROUND).id
    rgb = (255 * _geom_rgba(model, floor)[:3]).astype(np.uint8)
    if floor_is_flat(model):
        scene.add_grid(name, plane_color=rgb, plane_opacity=1.0, infinite_grid=True, position=position)
        return
    hfield = model.geom_dataid[floor]
    rows, cols, adr = model.hfield_nrow[hfield], model.hfield_ncol[hfield], model.hfield_adr[hfield]
    half_x, half_y, elevation = model.hfield_size[hfield][:3]
    heights = model.hfield_data[adr : adr + rows * cols].reshape(rows, cols) * elevation  # above the geom
    x, y = np.linspace(-half_x, half_x, cols), np.linspace(-half_y, half_y, rows)  # MuJoCo's sample grid
    # Every stride-th sample: a browser draws a quarter million vertices smoothly, not millions.
    s = math.ceil(math.sqrt(rows * cols / MAX_TERRAIN_VERTICES))
    vertices, faces = heightfield_mesh(heights[::s, ::s], x[::s], y[::s])
    scene.add_mesh_simple(name, vertices, faces, color=rgb, position=position + model.geom_pos[floor])


class RobotView:
    """R robots of one scene, each drawn at its pose plus a display offset, with red markers on the
    feet that touch the ground."""

    def __init__(
        self,
        scene: viser.SceneApi,
        name: str,
        model: mujoco.MjModel,
        foot_names: list[str],
        offsets: np.ndarray,
    ):
        self.offsets = offsets.astype(np.float32)  # [R, 3]
        self.size = robot_size(model)
        self.base_body = base_body(model)
        self._feet, self._foot_offsets = foot_anchors(model, foot_names)
        self._parts = robot_parts(model)
        robots = len(offsets)
        self._meshes = {}
        for kind, parts in self._parts.items():
            mesh = UNIT_MESHES[kind]
            count = robots * len(parts.body)
            self._meshes[kind] = scene.add_batched_meshes_simple(
                f"{name}/{kind}",
                mesh.vertices,
                mesh.faces,
                batched_wxyzs=np.tile(np.array([1, 0, 0, 0], np.float32), (count, 1)),
                batched_positions=np.zeros((count, 3), np.float32),
                batched_scales=np.tile(parts.scale, (robots, 1)),
                batched_colors=np.tile(parts.rgb, (robots, 1)),
                flat_shading=kind == "box",
                lod="off",
            )
        feet = robots * len(self._feet)
        sphere = UNIT_MESHES["sphere"]
        self._contacts = scene.add_batched_meshes_simple(
            f"{name}/contacts",
            sphere.vertices,
            sphere.faces,
            batched_wxyzs=np.tile(np.array([1, 0, 0, 0], np.float32), (feet, 1)),
            batched_positions=np.zeros((feet, 3), np.float32),
            batched_scales=np.zeros(feet, np.float32),
            batched_colors=CONTACT_RGB,
            lod="off",
        )

    def show(self, frame: Frame) -> None:
        """Pose every robot as in `frame`. Call it inside `server.atomic()`, so that clients never
        draw half a frame."""
        body_pos = frame.body_pos + self.offsets[:, None]  # [R, B, 3]
        for kind, parts in self._parts.items():
            positions, wxyzs = part_poses(parts, body_pos, frame.body_quat)
            self._meshes[kind].batched_positions = positions
            self._meshes[kind].batched_wxyzs = wxyzs
        feet = torch.from_numpy(body_pos[:, self._feet])  # [R, F, 3]
        offsets = torch.from_numpy(self._foot_offsets).expand_as(feet)
        turned = rotate(torch.from_numpy(frame.body_quat[:, self._feet]), offsets)
        self._contacts.batched_positions = (feet + turned).reshape(-1, 3).numpy()
        touching = frame.foot_contact.reshape(-1)  # [R·F]
        self._contacts.batched_scales = np.where(touching, CONTACT_RADIUS, 0.0).astype(np.float32)

    def base_position(self, frame: Frame, robot: int) -> np.ndarray:
        """Where `robot`'s base is drawn [3]."""
        return frame.body_pos[robot, self.base_body] + self.offsets[robot]
