"""Deployable policies: the schema of an export folder (`PolicySpec`) and a plain-MuJoCo runner of it.

`locomotion export` writes `policy.onnx` (obs [B, d] -> actions [B, nj]) and `policy.json`, a
`PolicySpec`: the robot and its compiled scene, the PD law and gains, the timing, and every observation
term's definition. This file is self-contained (mujoco, numpy, onnxruntime and the standard library
only), so it can be copied to another computer and run there:

    python deploy.py EXPORT_DIR                                  # one robot per eval command
    python deploy.py EXPORT_DIR --command 0.5,0,0 --seconds 20 --command 0,0,1 --seconds 5 --viewer

One policy step, as in training (`Controller.step`):
  1. obs = history frames stacked oldest first; a frame is each term's clip(scale · value, ±clip)
  2. a = policy.onnx(obs): the raw network output (an observation normalizer is inside the graph)
  3. q* = default_pos + action_scale · a, applied `action_delay` policy steps later
     (with `safety.enabled`: q* projected onto the joints' safe targets, `safe_target`)
  4. `decimation` × mj_step with τ = clip(kp (q* − q) − kd q̇, ±effort_limit) (position actuators)
  5. last_action = a
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import sys
import time
import types
import typing
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import mujoco
import numpy as np

# 2: joints' position and velocity limits, the safety filter; 3: its braking time and one-way coast
SCHEMA_VERSION = 3
PD_LAW = "tau = clip(kp * (q_target - q) - kd * qdot, -effort_limit, effort_limit)"
TARGET_LAW = "q_target = default_pos + scale * a"
COMMAND_ORDER = ("vx", "vy", "yaw_rate")
COMMAND_FRAME = (
    "vx forward and vy left in m/s, compared with base_lin_vel's x and y; yaw rate in rad/s about the "
    "base z axis, compared with base_ang_vel's z"
)


class DeployError(ValueError):
    """An export folder, policy.json or argument the runner cannot use: one line naming the value."""


# --- the schema ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Joint:
    """One actuated joint, in action order."""

    name: str
    default_pos: float  # rad: q_default, the target of a = 0
    kp: float  # N·m/rad
    kd: float  # N·m·s/rad
    effort_limit: float  # N·m: |τ| is clipped here
    position_range: tuple[float, float] | None  # rad: the MJCF joint's range; None: unlimited
    velocity_limit: float | None  # rad/s, the descriptor's; None: none given


@dataclass(frozen=True)
class Robot:
    name: str  # the robot descriptor's name
    mjcf: str  # the compiled scene as MJCF text: robot, floor, one position actuator per joint, sensors
    mjcf_sha256: str  # of mjcf's UTF-8 bytes
    base_body: str  # carries the free joint; the base_* terms are in its frame
    floor: str  # the ground geom: a horizontal plane
    # the feet, in foot_contact's order: each a body, geom or site of mjcf, whose ground contact the
    # mjcf's contact sensor foot_contact/<name> reads
    feet: tuple[str, ...]


@dataclass(frozen=True)
class Actions:
    """a, the network's output [nj] in joint order, -> q_target = default_pos + scale · a."""

    scale: float
    clip: float | None  # the runtime clips a to ±clip first; None: unclipped, as in training
    bound: float | None  # the graph bounds a to ±bound (tanh; SAC, TD3, DDPG); None: unbounded (PPO)


@dataclass(frozen=True)
class Control:
    pd_law: str  # PD_LAW: MuJoCo position actuators with the joints' gains compute it each sim step
    target_law: str  # TARGET_LAW
    sim_dt: float  # s per physics step
    decimation: int  # physics steps per policy step, q_target held
    integrator: str  # MuJoCo's: implicitfast
    policy_dt: float  # s: sim_dt · decimation
    action_delay: tuple[int, int]  # policy steps before q_target applies; training drew one per episode


@dataclass(frozen=True)
class Safety:
    """The safety filter on q* (`safe_target`): position and velocity limits by discrete-time
    control-barrier functions with rates α, and the PD torque inside the effort limit."""

    enabled: bool
    position_alpha: float  # α of the position limits' barrier, in (0, 1]
    velocity_alpha: float  # α of the velocity limits' barrier, in (0, 1]
    braking_time: float  # t_b, s: the position barrier's braking distance per unit of speed, ≥ 0
    # a joint whose PD settles within a policy step coasts only toward the limit it moves to
    one_way_coast: bool


# What schema 2's filter did, in the fields it lacked: no braking distance, every joint coasting both ways
SCHEMA_2_SAFETY = {"braking_time": 0.0, "one_way_coast": False}


@dataclass(frozen=True)
class ObsTerm:
    name: str
    size: int  # values in one frame
    definition: str  # what the value is: frame, offset, units
    scale: float  # the frame holds clip(scale · value, −clip, clip)
    clip: float
    params: dict[str, Any]  # the term's parameters in the task


@dataclass(frozen=True)
class Observations:
    """policy.onnx's input `obs` [B, size]: `history` frames, oldest first, each the terms in order."""

    terms: tuple[ObsTerm, ...]
    history: int  # a reset fills every frame with the first one
    size: int  # history · Σ term sizes
    normalizer: str  # "in_graph": the graph normalizes obs itself; "none": trained without one


@dataclass(frozen=True)
class Commands:
    order: tuple[str, ...]  # COMMAND_ORDER
    frame: str  # COMMAND_FRAME


@dataclass(frozen=True)
class Falls:
    """When a robot has fallen (training ends its episode)."""

    # any of these (bodies, geoms or sites of robot.mjcf, read by its sensors fall_contact/<name>)
    # touches the floor
    contact_bodies: tuple[str, ...]
    max_tilt: float | None  # rad between the base z axis and world z
    min_base_height: float | None  # m of the base above the floor


@dataclass(frozen=True)
class Start:
    """The start state: the default pose, standing on the floor; training turns it to a random yaw."""

    qpos: tuple[float, ...]  # [nq]
    qvel: tuple[float, ...]  # [nv]


@dataclass(frozen=True)
class Evaluation:
    """`locomotion eval`'s protocol: one robot per command for duration_s, errors after warmup_s."""

    commands: tuple[tuple[float, float, float], ...]
    duration_s: float
    warmup_s: float


@dataclass(frozen=True)
class PolicySpec:
    """Everything a runtime needs to drive the robot as training did (policy.json)."""

    schema_version: int
    task: str
    algo: str  # ppo, sac, td3 or ddpg
    onnx: str  # the graph's file beside policy.json: input "obs", output "actions"
    robot: Robot
    joints: tuple[Joint, ...]  # in action order
    actions: Actions
    control: Control
    safety: Safety
    observations: Observations
    commands: Commands
    falls: Falls
    start: Start
    evaluation: Evaluation


def spec_json(spec: PolicySpec) -> str:
    return json.dumps(dataclasses.asdict(spec), indent=2, ensure_ascii=False) + "\n"


def read_spec(text: str, where: str = "policy.json") -> PolicySpec:
    """Parse and check a policy.json; any problem is one DeployError naming the field."""
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as e:
        raise DeployError(f"{where} is not JSON: {e}") from None
    return spec_from_dict(raw, where)


def spec_from_dict(raw: Any, where: str) -> PolicySpec:
    """Check a policy.json's decoded JSON (a checkpoint holds the same); DeployError naming the field."""
    if not isinstance(raw, dict):
        raise DeployError(f"{where}: expected a JSON object, got {type(raw).__name__}")
    version = raw.get("schema_version")
    if version == 2:  # its safety filter had no braking distance, and no one-way coast
        safety = raw.get("safety")
        raw = (
            raw
            | {"schema_version": 3}
            | ({"safety": SCHEMA_2_SAFETY | safety} if isinstance(safety, dict) else {})
        )
    elif version != SCHEMA_VERSION:
        raise DeployError(f"{where}: schema_version is {version!r}; this runner reads {SCHEMA_VERSION} and 2")
    return _decode(PolicySpec, raw, "", where)


def _decode(tp: Any, value: Any, path: str, where: str) -> Any:
    """`value` as type `tp` (dataclasses, tuples, optionals, dicts, scalars), or DeployError at `path`."""

    def fail(expected: str) -> NoReturn:
        raise DeployError(f"{where}: {path}: expected {expected}, got {value!r}")

    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            fail("an object")
        hints, names = typing.get_type_hints(tp), [f.name for f in dataclasses.fields(tp)]
        unknown = [key for key in value if key not in names]
        if unknown:
            raise DeployError(f"{where}: unknown field {_join(path, unknown[0])!r}")
        missing = [name for name in names if name not in value]
        if missing:
            raise DeployError(f"{where}: missing field {_join(path, missing[0])!r}")
        kwargs = {name: _decode(hints[name], value[name], _join(path, name), where) for name in names}
        return typing.cast(Any, tp)(**kwargs)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        return None if value is None else _decode(args[0], value, path, where)
    if origin is tuple:
        if not isinstance(value, list) or (args[-1] is not Ellipsis and len(value) != len(args)):
            fail("a list" if args[-1] is Ellipsis else f"a list of {len(args)}")
        items = [args[0]] * len(value) if args[-1] is Ellipsis else list(args)
        return tuple(
            _decode(t, v, f"{path}[{i}]", where) for i, (t, v) in enumerate(zip(items, value, strict=True))
        )
    if origin is dict:
        return dict(value) if isinstance(value, dict) else fail("an object")
    if tp is float:
        return (
            float(value)
            if isinstance(value, int | float) and not isinstance(value, bool)
            else fail("a number")
        )
    if tp is int:
        return value if isinstance(value, int) and not isinstance(value, bool) else fail("an integer")
    if tp is str:
        return value if isinstance(value, str) else fail("a string")
    if tp is bool:
        return value if isinstance(value, bool) else fail("true or false")
    raise TypeError(f"unsupported field type {tp!r}")  # a bug in the schema, not in the file


def _join(path: str, name: str) -> str:
    return f"{path}.{name}" if path else name


# --- observations -------------------------------------------------------------------------------


@dataclass(frozen=True)
class Reading:
    """What the observation terms read at one policy step."""

    base_pos: np.ndarray  # [3] world, m
    base_quat: np.ndarray  # [4] w, x, y, z
    base_lin_vel: np.ndarray  # [3] base frame, m/s
    base_ang_vel: np.ndarray  # [3] base frame, rad/s
    projected_gravity: np.ndarray  # [3] base frame
    joint_pos: np.ndarray  # [nj] rad, absolute
    default_joint_pos: np.ndarray  # [nj] rad
    joint_vel: np.ndarray  # [nj] rad/s
    foot_contact: np.ndarray  # [n_feet] bool
    floor_height: float  # m
    command: np.ndarray  # [3] vx, vy, yaw rate
    last_action: np.ndarray  # [nj]


Term = Callable[[Reading, ObsTerm], np.ndarray]

# Each term this runner computes: its definition (what export writes into policy.json) and its value.
TERMS: dict[str, tuple[str, Term]] = {
    "base_lin_vel": (
        "base linear velocity in the base frame, R^T v with v the free joint's world-frame qvel[0:3] "
        "and R the base orientation; m/s",
        lambda r, t: r.base_lin_vel,
    ),
    "base_ang_vel": (
        "base angular velocity in the base frame (the free joint's qvel[3:6]); rad/s",
        lambda r, t: r.base_ang_vel,
    ),
    "projected_gravity": (
        "unit gravity direction in the base frame, R^T [0, 0, -1]",
        lambda r, t: r.projected_gravity,
    ),
    "velocity_commands": ("the command (vx, vy, yaw rate): see `commands`", lambda r, t: r.command),
    "joint_pos": (
        "joint positions relative to the default pose, q - default_pos, in joint order; rad (not absolute)",
        lambda r, t: r.joint_pos - r.default_joint_pos,
    ),
    "joint_vel": ("joint velocities dq/dt, in joint order; rad/s", lambda r, t: r.joint_vel),
    "last_action": (
        "the previous policy step's raw network output a (before scale; zeros after a reset)",
        lambda r, t: r.last_action,
    ),
    "foot_contact": (
        "1 where a foot (body, geom or site) touches the floor, else 0, in robot.feet order",
        lambda r, t: r.foot_contact.astype(np.float64),
    ),
    "base_height": (
        "base height above the floor; m",
        lambda r, t: np.array([r.base_pos[2] - r.floor_height]),
    ),
    "height_scan": (
        "base height above the floor at a grid of points around the base in its yaw frame (params: "
        "size forward x sideways m, resolution m; x slowest); m. On the flat floor every entry is the "
        "base height",
        lambda r, t: np.full(t.size, r.base_pos[2] - r.floor_height),
    ),
}


def rotate_inverse(quat: np.ndarray, vec: np.ndarray) -> np.ndarray:
    """R(q)ᵀ v for a unit quaternion (w, x, y, z)."""
    out = np.zeros(3)
    conjugate = np.array([quat[0], -quat[1], -quat[2], -quat[3]])
    mujoco.mju_rotVecQuat(out, np.asarray(vec, dtype=np.float64), conjugate)
    return out


# --- the safety filter --------------------------------------------------------------------------

Array = Any  # numpy arrays here; the env passes torch tensors [N, nj] to the same function


SAFETY_CONSTRAINTS = ("velocity", "position", "effort")  # `safe_intervals`' keys, in the order clipped


def safe_intervals(
    q: Array,
    qd: Array,
    previous: Array,
    limits: tuple[Array, Array, Array, Array],
    kp: Array,
    kd: Array,
    safety: Safety,
    dt: float,
    settles: Array,
) -> dict[str, tuple[Array, Array]]:
    """Each constraint's interval (low, high) of q* per joint, by name, in the order `safe_target`
    clips into them (the derivation: `locomotion/sim/safety.py`).

    q, q̇: the joints' state; `previous`: the target applied last step (q itself after a reset);
    `limits`: (q_lo, q_hi, v_max, τ_max), ±inf where a joint has none; kp, kd: the PD gains; dt: T,
    the policy period; `settles`: 1 for a joint whose PD settles within the step (`settles_within`),
    else 0. Every operation is elementwise and written once for numpy and torch alike.
    """
    q_low, q_high, v_max, tau_max = limits
    alpha_q, alpha_v, t_b = safety.position_alpha, safety.velocity_alpha, safety.braking_time
    error = q - previous  # e = q − q*_prev: a load holding the joint off its target
    drift = (1 - alpha_v) * qd
    # the coast c, T q̇ past the target; with the one-way coast, a joint that settles carries its
    # velocity only toward the limit it moves to: c_hi = max(q̇, 0) + (1 − s) min(q̇, 0), c_lo alike
    two_way = 1 - settles * float(safety.one_way_coast)
    coast_high = qd.clip(min=0) + two_way * qd.clip(max=0)
    coast_low = qd.clip(max=0) + two_way * qd.clip(min=0)
    # h = distance to the limit − braking distance t_b · (speed toward it)
    h_low = q - q_low + t_b * qd.clip(max=0)
    h_high = q_high - q - t_b * qd.clip(min=0)
    return {
        # V: q* ∈ q + T [(1 − α_v) q̇ − α_v v_max, (1 − α_v) q̇ + α_v v_max]
        "velocity": (q + dt * (drift - alpha_v * v_max), q + dt * (drift + alpha_v * v_max)),
        # P: q* ∈ [q − α_q h_lo − T c_lo − min(e, 0), q + α_q h_hi − T c_hi − max(e, 0)]
        "position": (
            q - dt * coast_low - alpha_q * h_low - error.clip(max=0),
            q - dt * coast_high + alpha_q * h_high - error.clip(min=0),
        ),
        # E: q* ∈ q + [(kd q̇ − τ_max) / kp, (kd q̇ + τ_max) / kp]
        "effort": (q + (kd * qd - tau_max) / kp, q + (kd * qd + tau_max) / kp),
    }


def settles_within(kp: np.ndarray, kd: np.ndarray, inverse_inertia: np.ndarray, dt: float) -> np.ndarray:
    """1.0 for each joint whose PD, from rest, first reaches its target within dt, else 0.0: a
    continuous-time test on the inertia 1 / I⁻¹ that MuJoCo's `dof_invweight0` gives, (M⁻¹)ᵢᵢ at the
    model's reference pose with the base and the other joints free. With ω = √(kp / I) and
    ζ = kd / (2 I ω), an underdamped step response crosses its target first at
    t = (π − arccos ζ) / (ω √(1 − ζ²)), so never before ωT = π/2; an overdamped one (ζ ≥ 1) never."""
    # ζ ≥ 1 never crosses (t = π / 0 = inf), nor does a joint without stiffness (kp = 0: NaN)
    with np.errstate(divide="ignore", invalid="ignore"):
        omega = np.sqrt(kp * inverse_inertia)
        zeta = np.minimum(kd * inverse_inertia / (2 * omega), 1.0)
        crossing = (np.pi - np.arccos(zeta)) / (omega * np.sqrt(1 - zeta**2))
    return (crossing <= dt).astype(np.float64)


def safe_target(target: Array, intervals: dict[str, tuple[Array, Array]]) -> Array:
    """The safe PD target nearest to q* `target`, per joint: clipped into each of `safe_intervals`
    in turn, so that where they do not meet the last (effort) wins."""
    for low, high in intervals.values():
        target = target.clip(low, high)
    return target


# --- the scene ----------------------------------------------------------------------------------


class Scene:
    """The spec's model (gains, timestep and integrator from the spec) and the indices the loop needs."""

    def __init__(self, spec: PolicySpec, where: str = "policy.json"):
        robot = spec.robot
        if hashlib.sha256(robot.mjcf.encode()).hexdigest() != robot.mjcf_sha256:
            raise DeployError(f"{where}: robot.mjcf does not match robot.mjcf_sha256")
        try:
            model = mujoco.MjModel.from_xml_string(robot.mjcf)
        except ValueError as e:
            raise DeployError(
                f"{where}: robot.mjcf does not compile: {str(e).strip().splitlines()[0]}"
            ) from None
        self.spec, self.model = spec, model
        hinges = [
            model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE
        ]
        bodies = [model.body(b).name for b in range(1, model.nbody)]
        for i, joint in enumerate(spec.joints):
            _check_name(f"{where}: joints[{i}].name", joint.name, hinges, "joint")
        _check_name(f"{where}: robot.base_body", robot.base_body, bodies, "body", "bodies")
        self.foot_sensors = self._sensors("foot_contact", robot.feet, f"{where}: robot.feet")
        self.fall_sensors = self._sensors(
            "fall_contact", spec.falls.contact_bodies, f"{where}: falls.contact_bodies"
        )
        geoms = [model.geom(g).name for g in range(model.ngeom)]
        _check_name(f"{where}: robot.floor", robot.floor, geoms, "geom")
        if len(spec.start.qpos) != model.nq or len(spec.start.qvel) != model.nv:
            raise DeployError(
                f"{where}: start.qpos/qvel have {len(spec.start.qpos)}/{len(spec.start.qvel)} values, "
                f"robot.mjcf has nq={model.nq}, nv={model.nv}"
            )
        self.floor = model.geom(robot.floor).id
        if model.geom_type[self.floor] != mujoco.mjtGeom.mjGEOM_PLANE:
            raise DeployError(f"{where}: robot.floor {robot.floor!r} is not a plane")
        base = model.body(robot.base_body)
        free = base.jntadr[0] if base.jntnum[0] else -1
        if free < 0 or model.jnt_type[free] != mujoco.mjtJoint.mjJNT_FREE:
            raise DeployError(f"{where}: robot.base_body {robot.base_body!r} has no free joint")
        self.base_qpos, self.base_dof = int(model.jnt_qposadr[free]), int(model.jnt_dofadr[free])
        ids = [model.joint(j.name).id for j in spec.joints]
        self.qpos_adr, self.dof_adr = model.jnt_qposadr[ids], model.jnt_dofadr[ids]
        self.actuators = np.array(
            [self._actuator(joint_id, f"{where}: joints[{i}]") for i, joint_id in enumerate(ids)]
        )
        self.default_pos = np.array([j.default_pos for j in spec.joints])
        for name in ("position_alpha", "velocity_alpha"):
            alpha = getattr(spec.safety, name)
            if not 0 < alpha <= 1:
                raise DeployError(f"{where}: safety.{name} must be in (0, 1], got {alpha}")
        if not spec.safety.braking_time >= 0:
            raise DeployError(f"{where}: safety.braking_time must be >= 0, got {spec.safety.braking_time}")
        joints = spec.joints
        if spec.safety.enabled:  # the effort limit's interval divides by kp
            for i, joint in enumerate(joints):
                if not joint.kp > 0:
                    raise DeployError(f"{where}: safety.enabled needs kp > 0; joints[{i}].kp is {joint.kp}")
        self.kp, self.kd = np.array([j.kp for j in joints]), np.array([j.kd for j in joints])
        inverse_inertia = self.model.dof_invweight0[self.dof_adr]
        self.settles = settles_within(self.kp, self.kd, inverse_inertia, spec.control.policy_dt)
        self.limits = (  # (q_lo, q_hi, v_max, τ_max) of `safe_intervals`
            np.array([-math.inf if j.position_range is None else j.position_range[0] for j in joints]),
            np.array([math.inf if j.position_range is None else j.position_range[1] for j in joints]),
            np.array([math.inf if j.velocity_limit is None else j.velocity_limit for j in joints]),
            np.array([j.effort_limit for j in joints]),
        )
        self._apply_control(spec, where)

    def _sensors(self, block: str, names: Sequence[str], where: str) -> np.ndarray:
        """The sensordata address of each part's contact sensor `<block>/<name>` (its contact count;
        the names `locomotion.sim.sensors.sensor_name` gives, spelled out: this runner needs only mujoco)."""
        model, addresses = self.model, []
        for name in names:
            sensor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"{block}/{name}")
            if sensor < 0 or model.sensor_type[sensor] != mujoco.mjtSensor.mjSENS_CONTACT:
                raise DeployError(f"{where}: robot.mjcf has no contact sensor {block}/{name} for {name!r}")
            addresses.append(model.sensor_adr[sensor])
        return np.array(addresses, dtype=int)

    def _actuator(self, joint_id: int, where: str) -> int:
        model = self.model
        for a in range(model.nu):
            if (
                model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                and model.actuator_trnid[a, 0] == joint_id
            ):
                return a
        raise DeployError(f"{where}: robot.mjcf has no actuator on joint {model.joint(joint_id).name!r}")

    def _apply_control(self, spec: PolicySpec, where: str) -> None:
        """The spec's PD gains, effort limits, timestep and integrator, written into the model."""
        model, control = self.model, spec.control
        integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{control.integrator.upper()}", None)
        if integrator is None:
            valid = [i.name[6:].lower() for i in mujoco.mjtIntegrator]
            raise DeployError(f"{where}: control.integrator {control.integrator!r} is not one of {valid}")
        if control.decimation < 1 or not control.sim_dt > 0:
            raise DeployError(f"{where}: control.decimation and sim_dt must be positive")
        model.opt.timestep, model.opt.integrator = control.sim_dt, integrator
        for a, joint in zip(self.actuators, spec.joints, strict=True):
            # position actuator: τ = gain · ctrl + bias = kp q* − kp q − kd q̇, clipped to ±effort_limit
            model.actuator_gaintype[a], model.actuator_biastype[a] = (
                mujoco.mjtGain.mjGAIN_FIXED,
                mujoco.mjtBias.mjBIAS_AFFINE,
            )
            model.actuator_gainprm[a, :3] = (joint.kp, 0, 0)
            model.actuator_biasprm[a, :3] = (0, -joint.kp, -joint.kd)
            model.actuator_forcelimited[a] = 1
            model.actuator_forcerange[a] = (-joint.effort_limit, joint.effort_limit)

    def read(self, data: mujoco.MjData, command: np.ndarray, last_action: np.ndarray) -> Reading:
        q, v = data.qpos, data.qvel
        quat = q[self.base_qpos + 3 : self.base_qpos + 7].copy()
        return Reading(
            base_pos=q[self.base_qpos : self.base_qpos + 3].copy(),
            base_quat=quat,
            base_lin_vel=rotate_inverse(quat, v[self.base_dof : self.base_dof + 3]),
            base_ang_vel=v[self.base_dof + 3 : self.base_dof + 6].copy(),
            projected_gravity=rotate_inverse(quat, np.array([0.0, 0.0, -1.0])),
            joint_pos=q[self.qpos_adr].copy(),
            default_joint_pos=self.default_pos,
            joint_vel=v[self.dof_adr].copy(),
            foot_contact=data.sensordata[self.foot_sensors] > 0,
            floor_height=float(self.model.geom_pos[self.floor, 2]),
            command=np.asarray(command, dtype=np.float64),
            last_action=np.asarray(last_action, dtype=np.float64),
        )

    def fallen(self, data: mujoco.MjData) -> bool:
        """The spec's fall criteria: a fall part on the floor, too much tilt, or the base too low. Contacts
        are the sensors' of the last mj_step (or mj_forward)."""
        falls = self.spec.falls
        if (data.sensordata[self.fall_sensors] > 0).any():
            return True
        quat = data.qpos[self.base_qpos + 3 : self.base_qpos + 7]
        tilt = math.acos(min(1.0, max(-1.0, 1.0 - 2.0 * (quat[1] ** 2 + quat[2] ** 2))))
        if falls.max_tilt is not None and tilt > falls.max_tilt:
            return True
        height = data.qpos[self.base_qpos + 2] - self.model.geom_pos[self.floor, 2]
        return falls.min_base_height is not None and bool(height < falls.min_base_height)


def _check_name(field: str, name: str, valid: Sequence[str], kind: str, plural: str = "") -> None:
    if name not in valid:
        raise DeployError(
            f"{field} {name!r} is not a {kind} of robot.mjcf; its {plural or kind + 's'} are {sorted(valid)}"
        )


# --- the policy loop ----------------------------------------------------------------------------


class Controller:
    """One robot's policy loop: observation -> policy.onnx -> delayed PD targets -> mj_step."""

    def __init__(self, scene: Scene, session: Any, action_delay: int = 0, where: str = "policy.json"):
        spec = scene.spec
        self.scene, self.spec, self.session = scene, spec, session
        for i, term in enumerate(spec.observations.terms):
            if term.name not in TERMS:
                raise DeployError(
                    f"{where}: observations.terms[{i}].name {term.name!r} is not a term this runner "
                    f"computes; it computes {sorted(TERMS)}"
                )
        frame = sum(t.size for t in spec.observations.terms)
        if frame * spec.observations.history != spec.observations.size:
            raise DeployError(
                f"{where}: observations.size is {spec.observations.size}, but the terms make "
                f"{frame} values x history {spec.observations.history}"
            )
        inputs, outputs = session.get_inputs()[0].shape, session.get_outputs()[0].shape
        if inputs[-1] != spec.observations.size or outputs[-1] != len(spec.joints):
            raise DeployError(
                f"{where}: {spec.onnx} maps {inputs[-1]} observations to {outputs[-1]} actions; the spec "
                f"says {spec.observations.size} to {len(spec.joints)}"
            )
        self.action_delay = action_delay
        self.reset()

    def reset(self) -> None:
        """Forget the last action, the observation history and the queued targets."""
        nj = len(self.spec.joints)
        self.last_action = np.zeros(nj)
        self._history: deque[np.ndarray] = deque(maxlen=self.spec.observations.history)
        self._targets = deque(
            [self.scene.default_pos] * (self.action_delay + 1), maxlen=self.action_delay + 1
        )
        self._applied: np.ndarray | None = None  # the last q* applied, for the safety filter

    def frame(self, data: mujoco.MjData, command: np.ndarray) -> np.ndarray:
        """This step's frame [Σ sizes]: each term's clip(scale · value, ±clip), in order."""
        reading = self.scene.read(data, command, self.last_action)
        parts = []
        for term in self.spec.observations.terms:
            value = np.asarray(TERMS[term.name][1](reading, term), dtype=np.float64)
            parts.append(np.clip(term.scale * value, -term.clip, term.clip))
        return np.concatenate(parts)

    def observe(self, data: mujoco.MjData, command: np.ndarray) -> np.ndarray:
        """policy.onnx's input [history · Σ sizes], oldest frame first; the first call fills the history."""
        frame = self.frame(data, command)
        if not self._history:
            self._history.extend([frame] * self.spec.observations.history)
        else:
            self._history.append(frame)
        return np.concatenate(self._history).astype(np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The network's actions a [nj] for one observation [d]."""
        (actions,) = self.session.run(["actions"], {"obs": obs[None, :]})
        return actions[0].astype(np.float64)

    def step(self, data: mujoco.MjData, command: np.ndarray) -> np.ndarray:
        """One policy step of `data`; returns the action taken."""
        spec = self.spec
        action = self.act(self.observe(data, command))
        applied = (
            action if spec.actions.clip is None else np.clip(action, -spec.actions.clip, spec.actions.clip)
        )
        self._targets.append(self.scene.default_pos + spec.actions.scale * applied)  # q*
        target = self._targets[0]
        if spec.safety.enabled:
            scene = self.scene
            q, qd = data.qpos[scene.qpos_adr], data.qvel[scene.dof_adr]
            previous = q if self._applied is None else self._applied
            dt = spec.control.policy_dt
            intervals = safe_intervals(
                q, qd, previous, scene.limits, scene.kp, scene.kd, spec.safety, dt, scene.settles
            )
            target = safe_target(target, intervals)
        self._applied = target
        data.ctrl[self.scene.actuators] = target
        for _ in range(spec.control.decimation):
            mujoco.mj_step(self.scene.model, data)
        self.last_action = action
        return action

    def start(self, data: mujoco.MjData) -> None:
        """Put `data` in the spec's start state and reset the loop."""
        mujoco.mj_resetData(self.scene.model, data)
        data.qpos[:] = self.spec.start.qpos
        data.qvel[:] = self.spec.start.qvel
        mujoco.mj_forward(self.scene.model, data)
        self.reset()


def load_export(folder: Path, action_delay: int | None = None) -> Controller:
    """The controller of an export folder (policy.json + the ONNX file it names)."""
    json_path = Path(folder) / "policy.json"
    if not Path(folder).is_dir():
        raise DeployError(f"{folder} is not a directory; give an export folder (policy.json, policy.onnx)")
    if not json_path.is_file():
        raise DeployError(f"{folder} holds no policy.json: is it an export folder?")
    spec = read_spec(json_path.read_text(), str(json_path))
    onnx_path = Path(folder) / spec.onnx
    if not onnx_path.is_file():
        raise DeployError(f"{json_path}: onnx names {spec.onnx!r}, which is not in {folder}")
    import onnxruntime  # here, so that the schema above needs only mujoco and numpy

    session = onnxruntime.InferenceSession(str(onnx_path), providers=["CPUExecutionProvider"])
    low, high = spec.control.action_delay
    delay = low if action_delay is None else action_delay
    if delay < 0:
        raise DeployError(f"--action-delay must be >= 0, got {delay}")
    if not low <= delay <= high:
        print(f"note: action delay {delay} is outside training's range [{low}, {high}]", file=sys.stderr)
    return Controller(Scene(spec, str(json_path)), session, delay, str(json_path))


# --- tracking -----------------------------------------------------------------------------------


@dataclass
class Tracking:
    """One command segment, measured as `locomotion eval` does: per step after the warm-up and until the
    first fall, lin-vel error ‖v*_xy − v_xy‖ (m/s) and yaw-rate error |ω*_z − ω_z| (rad/s), base frame."""

    command: tuple[float, float, float]
    lin_error: float = 0.0
    yaw_error: float = 0.0
    samples: int = 0
    steps_up: int = 0
    fell: bool = False
    distance: float = 0.0  # m from the segment's start to the last position before any fall

    def summary(self, policy_dt: float) -> dict[str, float]:
        return {
            "lin_vel_error": self.lin_error / self.samples if self.samples else math.nan,
            "yaw_rate_error": self.yaw_error / self.samples if self.samples else math.nan,
            "fall_rate": float(self.fell),
            "mean_episode_length_s": self.steps_up * policy_dt,
            "distance_m": self.distance,
        }


def overall(segments: Sequence[Tracking], policy_dt: float) -> dict[str, float]:
    """The table's `all` row: errors over every counted step, the rest averaged over segments."""
    samples = sum(s.samples for s in segments)
    rows = [s.summary(policy_dt) for s in segments]
    return {
        "lin_vel_error": sum(s.lin_error for s in segments) / samples if samples else math.nan,
        "yaw_rate_error": sum(s.yaw_error for s in segments) / samples if samples else math.nan,
        **{
            key: sum(r[key] for r in rows) / len(rows)
            for key in ("fall_rate", "mean_episode_length_s", "distance_m")
        },
    }


def run_schedule(
    controller: Controller,
    schedule: Sequence[tuple[tuple[float, float, float], float]],
    warmup_s: float,
    on_step: Callable[[mujoco.MjData], bool] | None = None,
) -> list[Tracking]:
    """One robot from the start state through (command, seconds) segments; stops at a fall (the rest
    count as fallen) or when `on_step` (the viewer) returns False."""
    model, spec = controller.scene.model, controller.spec
    dt = spec.control.policy_dt
    data = mujoco.MjData(model)
    controller.start(data)
    warmup, step = round(warmup_s / dt), 0
    segments = [Tracking(command) for command, _ in schedule]
    up = True
    for segment, (command, seconds) in zip(segments, schedule, strict=True):
        start_xy = data.qpos[controller.scene.base_qpos : controller.scene.base_qpos + 2].copy()
        end_xy = start_xy
        target = np.array(command)
        for _ in range(round(seconds / dt) if up else 0):
            controller.step(data, target)
            step += 1
            up = not controller.scene.fallen(data)
            if not up:
                break
            reading = controller.scene.read(data, target, controller.last_action)
            segment.steps_up += 1
            end_xy = reading.base_pos[:2]
            if step > warmup:
                segment.lin_error += float(np.linalg.norm(target[:2] - reading.base_lin_vel[:2]))
                segment.yaw_error += abs(target[2] - reading.base_ang_vel[2])
                segment.samples += 1
            if on_step is not None and not on_step(data):
                return segments
        segment.fell = not up
        segment.distance = float(np.linalg.norm(end_xy - start_xy))
    return segments


def format_table(title: str, rows: Sequence[tuple[str, dict[str, float]]]) -> str:
    """The tracking table of `locomotion eval` and of this runner: one row per command, then `all`."""
    lines = [
        title,
        f"{'command (vx, vy, wz)':>24}  {'lin-vel err m/s':>15}  {'yaw err rad/s':>13}  "
        f"{'falls':>6}  {'episode s':>9}  {'distance m':>10}",
    ]
    for label, r in rows:
        errors = f"{number_cell(r['lin_vel_error'], 15, 3)}  {number_cell(r['yaw_rate_error'], 13, 3)}"
        lines.append(
            f"{label:>24}  {errors}  {100 * r['fall_rate']:5.1f}%  {r['mean_episode_length_s']:9.2f}  "
            f"{r['distance_m']:10.2f}"
        )
    return "\n".join(lines)


def number_cell(value: float, width: int, decimals: int) -> str:
    """`value` to `decimals` places in `width` columns, or "-" where it is undefined (NaN: a mean over
    no samples, e.g. tracking errors when every robot fell before the warm-up ended)."""
    return f"{value:{width}.{decimals}f}" if math.isfinite(value) else f"{'-':>{width}}"


def command_label(command: Sequence[float]) -> str:
    vx, vy, wz = command
    return f"({vx:+.1f}, {vy:+.1f}, {wz:+.1f})"


# --- command line -------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("export_dir", type=Path, help="folder with policy.json and policy.onnx")
    parser.add_argument(
        "--command",
        dest="commands",
        action="append",
        type=_command,
        default=[],
        metavar="VX,VY,YAW",
        help="one segment's command (m/s, m/s, rad/s); repeatable, run in order "
        "(default: one robot per eval command)",
    )
    parser.add_argument(
        "--seconds",
        action="append",
        type=float,
        default=[],
        help="each --command's duration, in the same order (default: the eval duration)",
    )
    parser.add_argument("--warmup", type=float, default=None, help="s before errors count (default: eval's)")
    parser.add_argument(
        "--action-delay", type=int, default=None, help="policy steps (default: training's minimum)"
    )
    parser.add_argument(
        "--viewer", action="store_true", help="show the run in mujoco.viewer (needs a display)"
    )


def _command(text: str) -> tuple[float, float, float]:
    try:
        vx, vy, wz = (float(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected VX,VY,YAW (three numbers), got {text!r}") from None
    return vx, vy, wz


def run(args: argparse.Namespace) -> str:
    """Run the export as the arguments ask; returns the table."""
    if args.seconds and len(args.seconds) != len(args.commands):
        raise DeployError(
            f"give one --seconds per --command: {len(args.commands)} --command, {len(args.seconds)} --seconds"
        )
    if any(not s > 0 for s in args.seconds):
        raise DeployError(f"--seconds must be > 0, got {args.seconds}")
    if (
        args.viewer
        and sys.platform.startswith("linux")
        and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    ):
        raise DeployError("--viewer needs a display, and neither DISPLAY nor WAYLAND_DISPLAY is set")
    controller = load_export(args.export_dir, args.action_delay)
    spec = controller.spec
    warmup = spec.evaluation.warmup_s if args.warmup is None else args.warmup
    on_step = _viewer(controller) if args.viewer else None
    if args.commands:  # one robot through the segments
        seconds = args.seconds or [spec.evaluation.duration_s] * len(args.commands)
        segments = run_schedule(controller, list(zip(args.commands, seconds, strict=True)), warmup, on_step)
        robots = 1
    else:  # eval's protocol: one robot per command
        duration = spec.evaluation.duration_s
        segments = [
            run_schedule(controller, [(c, duration)], warmup, on_step)[0] for c in spec.evaluation.commands
        ]
        robots = len(segments)
    dt = spec.control.policy_dt
    rows = [(command_label(s.command), s.summary(dt)) for s in segments]
    rows.append(("all", overall(segments, dt)))
    title = f"sim2sim {spec.task}  export {args.export_dir}  robots {robots}  mujoco {mujoco.__version__}"
    return format_table(title, rows)


def _viewer(controller: Controller) -> Callable[[mujoco.MjData], bool]:
    """A per-step callback that shows `data` in mujoco.viewer in real time; False once it is closed."""
    import mujoco.viewer

    state: dict[str, Any] = {}

    def show(data: mujoco.MjData) -> bool:
        if state.get("data") is not data:  # a new robot: a new window
            if "viewer" in state:
                state["viewer"].close()
            state["viewer"] = mujoco.viewer.launch_passive(controller.scene.model, data)
            state["data"], state["next"] = data, time.monotonic()
        viewer = state["viewer"]
        viewer.sync()
        state["next"] += controller.spec.control.policy_dt
        time.sleep(max(0.0, state["next"] - time.monotonic()))
        return bool(viewer.is_running())

    return show


class _OneLineParser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


def main(argv: list[str] | None = None) -> int:
    parser = _OneLineParser(
        prog="sim2sim", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    add_arguments(parser)
    args = parser.parse_args(argv)
    try:
        print(run(args))
    except DeployError as e:
        print(f"sim2sim: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
