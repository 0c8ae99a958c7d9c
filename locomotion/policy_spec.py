"""The deployable schema (`locomotion.deploy.PolicySpec`) of a checkpoint or of an env: what `export`
writes as policy.json, and what play and eval check a checkpoint against."""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import mujoco
import numpy as np

from locomotion.algos import algorithm
from locomotion.config import TaskConfig
from locomotion.deploy import (
    COMMAND_FRAME,
    COMMAND_ORDER,
    PD_LAW,
    SCHEMA_VERSION,
    TARGET_LAW,
    TERMS,
    Actions,
    Commands,
    Control,
    Evaluation,
    Falls,
    Joint,
    Observations,
    ObsTerm,
    PolicySpec,
    Robot,
    Safety,
    Start,
)
from locomotion.env.observations import OBSERVATIONS
from locomotion.env.terminations import TERMINATIONS
from locomotion.errors import UserInputError
from locomotion.robot import load_robot
from locomotion.sim.safety import joint_limits
from locomotion.sim.scene import GROUND, Scene, build_scene

if TYPE_CHECKING:
    from locomotion.env.env import LocomotionEnv

ONNX_FILE = "policy.onnx"


def policy_spec(task: TaskConfig, scene: Scene, sizes: Sequence[tuple[str, int]], algo: str) -> PolicySpec:
    """The spec of `task`'s policy on `scene`, whose `policy` observation terms have `sizes` (name, size)."""
    group = task.observations["policy"]
    terms = []
    for name, size in sizes:
        cfg = group.terms[name]
        term, params = OBSERVATIONS.check(name, cfg.params, f"observations.policy.terms.{name}")
        definition = TERMS[name][0] if name in TERMS else _first_line(term)
        terms.append(ObsTerm(name, size, definition, cfg.scale, cfg.clip, _with_defaults(term, params)))
    entry = algorithm(algo, kind="policy type")
    algo_cfg = entry.settings(task)
    table, model = scene.joints, scene.model
    low, high, velocity, _ = joint_limits(scene)
    return PolicySpec(
        schema_version=SCHEMA_VERSION,
        task=task.name,
        algo=algo,
        onnx=ONNX_FILE,
        robot=Robot(
            name=scene.robot.name,
            mjcf=scene.xml,
            mjcf_sha256=hashlib.sha256(scene.xml.encode()).hexdigest(),
            base_body=scene.robot.base_body,
            floor=GROUND,
            feet=scene.robot.feet,
        ),
        joints=tuple(
            Joint(
                name,
                float(table.default_pos[i]),
                float(table.kp[i]),
                float(table.kd[i]),
                float(table.effort_limit[i]),
                (float(low[i]), float(high[i])) if np.isfinite(low[i]) else None,
                float(velocity[i]) if np.isfinite(velocity[i]) else None,
            )
            for i, name in enumerate(table.names)
        ),
        actions=Actions(
            scale=float(scene.robot.action_scale),
            clip=None,
            bound=float(algo_cfg.action_bound) if entry.bounded_actions else None,
        ),
        control=Control(
            pd_law=PD_LAW,
            target_law=TARGET_LAW,
            sim_dt=float(model.opt.timestep),
            decimation=task.sim.decimation,
            integrator=mujoco.mjtIntegrator(model.opt.integrator).name.removeprefix("mjINT_").lower(),
            policy_dt=task.policy_dt,
            action_delay=task.sim.action_delay,
        ),
        safety=Safety(**dataclasses.asdict(task.safety)),
        observations=Observations(
            terms=tuple(terms),
            history=group.history,
            size=group.history * sum(size for _, size in sizes),
            normalizer="in_graph" if algo_cfg.obs_normalization else "none",
        ),
        commands=Commands(order=COMMAND_ORDER, frame=COMMAND_FRAME),
        falls=_falls(task, scene),
        start=Start(qpos=tuple(float(q) for q in scene.home_qpos), qvel=tuple(0.0 for _ in range(model.nv))),
        evaluation=Evaluation(task.eval.commands, task.eval.duration_s, task.eval.warmup_s),
    )


def flat_ground_spec(task: TaskConfig, sizes: Sequence[tuple[str, int]], algo: str) -> PolicySpec:
    """The spec of `task`'s policy on its robot's scene built on flat ground (a terrain task's policy,
    too, runs sim-to-sim on the plane): what a checkpoint keeps, and export writes."""
    return policy_spec(task, build_scene(load_robot(task.robot), dt=task.sim.dt), sizes, algo)


def env_spec(env: LocomotionEnv, algo: str) -> PolicySpec:
    """The spec a policy driving `env` must have."""
    sizes = [(s.name, s.size) for s in env.observations.layout["policy"]]
    return policy_spec(env.cfg, env.sim.scene, sizes, algo)


def check_fits(checkpoint: PolicySpec, env: PolicySpec) -> None:
    """Raise unless the checkpoint's policy drives the env's joints from the env's observations."""

    def interface(spec: PolicySpec) -> dict[str, Any]:
        obs = spec.observations
        return {
            "drives joints": [j.name for j in spec.joints],
            "holds the default pose": [j.default_pos for j in spec.joints],
            "reads observations": [(t.name, t.size) for t in obs.terms],
            "scales observations by": [(t.name, t.scale, t.clip) for t in obs.terms],
            "stacks observation frames": obs.history,
            "scales actions by": spec.actions.scale,
            "runs every (s)": spec.control.policy_dt,
        }

    theirs, ours = interface(checkpoint), interface(env)
    for what, value in theirs.items():
        if value != ours[what]:
            raise UserInputError(
                f"The checkpoint's policy ({checkpoint.task}) {what} {_short(value)}, "
                f"this task ({env.task}) {_short(ours[what])}"
            )


def _short(value: Any) -> str:
    return f"{value[:3]}..." if isinstance(value, list) and len(value) > 3 else str(value)


def _first_line(term: Callable) -> str:
    return (inspect.getdoc(term) or term.__name__).splitlines()[0]


def _with_defaults(term: Callable, params: dict[str, Any]) -> dict[str, Any]:
    """A term's keyword parameters: the task's values, else the term's defaults."""
    signature = inspect.signature(term.__init__ if inspect.isclass(term) else term)
    defaults = {
        p.name: p.default
        for p in signature.parameters.values()
        if p.kind is inspect.Parameter.KEYWORD_ONLY and p.default is not inspect.Parameter.empty
    }
    return defaults | params


def _falls(task: TaskConfig, scene: Scene) -> Falls:
    """The task's fall terminations, as the runner checks them."""

    def param(name: str, key: str) -> float | None:
        if name not in task.terminations:
            return None
        term, params = TERMINATIONS.check(name, task.terminations[name].params, f"terminations.{name}")
        return float(_with_defaults(term, params)[key])

    contact = scene.robot.fall_bodies if "fall_contact" in task.terminations else ()
    return Falls(contact, param("bad_orientation", "limit"), param("base_too_low", "min_height"))
