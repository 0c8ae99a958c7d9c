"""A safety filter on PD targets: the least change of q* that keeps each joint inside its position
and velocity limits (discrete-time control-barrier functions) and its PD torque inside the effort
limit. The equations run in `locomotion.deploy.safe_intervals`, written once for numpy and torch, so
that the env (training, eval, play) and the export's plain-MuJoCo runner filter alike.

Per joint, with T the policy period, q, q̇ the joint's state at a policy step k, q*_prev the target
applied at step k − 1 (q itself after a reset) and e = q − q*_prev its tracking error:

  Model of one step:  q_{k+1} = q* + T c + d.
    The joint reaches its target, carried on by its present velocity, the coast c = q̇. A joint
    whose PD settles within the step (`deploy.settles_within`: from rest it reaches its target by T;
    g1's ankles, ωT 4.1 to 4.6, and no joint of go1, ωT ≤ 1.13, nor g1's others) lands on its
    target and rebounds rather than coasting on: with `one_way_coast` its coast counts only toward
    the limit it moves to, c = max(q̇, 0) for q_hi and min(q̇, 0) for q_lo. d is the part of the present
    error that pushes toward the limit considered (d = max(e, 0) for q_hi, min(e, 0) for q_lo): a
    load that holds the joint beyond its target, which the PD is not overcoming, is assumed to stay.
    Its velocity after the step: q̇_{k+1} = (q* − q) / T for V (the PD's own speed), and q̇ kept for
    P's braking distance (a joint under a load, a calf under the body's weight, sinks at a steady
    speed while its PD only balances the load).

  Barrier:  h(x) ≥ 0 is safe, and each step keeps h(x_{k+1}) ≥ (1 − α) h(x_k) with α in (0, 1],
    so h can shrink by at most the fraction α per step and never crosses zero.

  P, positions:  h = distance to the limit − braking distance t_b · (speed toward it), α = α_q:
    h_hi = q_hi − q − t_b max(q̇, 0),  h_lo = q − q_lo − t_b max(−q̇, 0)  (t_b = `braking_time`);
    the speed being kept, the braking distance is the same on both sides of the inequality, so
    q* ≤ q + α_q h_hi − T c_hi − max(e, 0),   q* ≥ q − α_q h_lo − T c_lo − min(e, 0).
    By default t_b = 0.06 s (3 policy steps at 50 Hz): the one-step barrier (t_b = 0) let go1's
    calves sink out of their ranges at 1 to 3.4 rad/s (below).
  V, velocities:  h = v_max − q̇ and h = v_max + q̇, with α = α_v:
    q* ∈ q + T [(1 − α_v) q̇ − α_v v_max, (1 − α_v) q̇ + α_v v_max].
  E, effort:  |kp (q* − q) − kd q̇| ≤ τ_max, the PD torque at the step's start:
    q* ∈ q + [(kd q̇ − τ_max) / kp, (kd q̇ + τ_max) / kp].

Projection. Every constraint is an interval of q* for one joint, so the least-squares projection
argmin ‖q*_safe − q*‖² onto P ∩ V ∩ E splits into one clip per joint, onto the interval's
intersection. It is computed as clip(clip(clip(q*, V), P), E): clipping into one interval and then
into another equals clipping into their intersection whenever that is not empty. A target already
inside all three is returned unchanged.

When the intersection is empty (a joint too fast, or too loaded, to be stopped inside its limits
at the torque the motor has), the later clip wins: E over P over V. The effort limit is a fact the
motor enforces anyway, and its end nearest the other intervals is the strongest braking it can
give; position limits (end stops) outrank velocity limits (a rating). P alone is empty only when
|e| > α_q (q_hi − q_lo − t_b |q̇|); its clip then gives its upper end.

A joint without position or velocity limits gets ±inf there, so that constraint is void. The model
is coarse (a soft PD lags its target and overshoots it), which the velocity, load and braking terms
absorb only in part. Under uniform random actions of ±20 (tests/sim/test_safety.py's walk, seeds 1
to 15) go1's joints stay inside their ranges (with t_b = 0, three walks passed them by up to 0.039
rad: a calf held down by the body's weight, its motor well inside its 35.5 N·m, sank for five steps
while the one-step model expected it to stop). g1's ankles stay inside theirs (seeds 1 to 30) only
with α_v = 0.05 (g1-flat's and g1-rough's setting) and the one-way coast (without it, seed 21's
passed its range by 0.003 rad: an ankle moving away from its lower limit was expected to coast
0.085 rad on, was given a target 4 mrad inside the limit, and overshot it). At α_v = 0.5 they
passed them by 0.03 to 0.14 rad on every seed, driven by loads
through the foot beyond the motors' 50 N·m for several steps, which this barrier, reading only the
joint's own state, does not foresee (ankle targets kept within 10 % of the way from the default
pose to a limit held them on all 15 walks; within 30 %, on 8). A small α_v slows every joint's
target, and so the body, and with it those loads; it changes more targets (93 to 94 % of an
untrained g1 policy's, against 59 to 60 %). Why the ankles coast one way: their PD (ω T ≈ 4)
reaches its target within a step and rebounds, so q̇ at a step's end says little of the next step (a
fit of q_{k+1} − q* on T q̇ gives −0.12 to 0.16 on g1's ankles, 0.76 to 1.43 on go1's joints). The
one-way coast on every joint held g1's 30 walks too but let go1's pass a range on 7 of 15: go1's
soft PDs do carry on, and the targets beyond q that brake a joint running toward its other limit
would be cut.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np
import torch

from locomotion.config import SafetyConfig
from locomotion.deploy import SAFETY_CONSTRAINTS, Safety, safe_intervals, safe_target, settles_within
from locomotion.errors import UserInputError
from locomotion.sim.scene import Scene

if TYPE_CHECKING:  # Warp loads only where a sim is built, not where a checkpoint is read
    from locomotion.sim.batched import BatchedSim


def joint_limits(scene: Scene) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(q_lo, q_hi, v_max, τ_max) [nj] of the actuated joints: the MJCF's ranges (±inf where a joint
    is not limited), the descriptor's velocity limits (inf where none) and effort limits."""
    model = scene.model
    ids = [model.joint(name).id for name in scene.joints.names]
    limited = model.jnt_limited[ids].astype(bool)
    low = np.where(limited, model.jnt_range[ids, 0], -np.inf)
    high = np.where(limited, model.jnt_range[ids, 1], np.inf)
    return low, high, scene.joints.velocity_limit, scene.joints.effort_limit


class SafetyFilter:
    """`safe_target` on every env's PD targets [N, nj], reading the joints' state and the per-world
    PD gains (randomized) from the simulator, with its interventions summed on the device.

    Graph-safe: the targets it applied and its corrections are kept in place, and nothing is read
    back until `log()`.
    """

    def __init__(self, cfg: SafetyConfig, sim: BatchedSim, policy_dt: float):
        scene = sim.scene
        if not (scene.joints.kp > 0).all():
            raise UserInputError(f"safety.enabled needs kp > 0 on every joint; {scene.robot.name} has kp 0")
        self._sim, self._dt = sim, policy_dt
        self._spec = Safety(**dataclasses.asdict(cfg))  # the same fields
        device = sim.device
        self._qpos_adr = torch.as_tensor(scene.joint_qpos_adr, device=device)
        self._dof_adr = torch.as_tensor(scene.joint_dof_adr, device=device)
        low, high, velocity, effort = (
            torch.as_tensor(x, dtype=torch.float32, device=device) for x in joint_limits(scene)
        )
        self._limits = (low, high, velocity, effort)
        joints, inverse_inertia = scene.joints, scene.model.dof_invweight0[scene.joint_dof_adr]
        settles = settles_within(joints.kp, joints.kd, inverse_inertia, policy_dt)  # from the nominal gains
        self._settles = torch.as_tensor(settles, dtype=torch.float32, device=device)
        self.applied = self._joint_pos().clone()  # q*_prev [N, nj]
        self.correction = torch.zeros_like(self.applied)  # q*_safe − q* of the last call [N, nj]
        # Σ over steps of the share changed, the mean |Δq*|, and the share outside each constraint
        self._sums = torch.zeros(2 + len(SAFETY_CONSTRAINTS), device=device)
        self._steps = torch.zeros((), device=device)

    def _joint_pos(self) -> torch.Tensor:
        return self._sim.qpos[:, self._qpos_adr]

    def __call__(self, targets: torch.Tensor) -> torch.Tensor:
        """The safe targets [N, nj] nearest to `targets` [N, nj]."""
        sim = self._sim
        kp, kd = sim.actuator_gainprm[..., 0], -sim.actuator_biasprm[..., 2]  # τ = kp q* − kp q − kd q̇
        q, qd = self._joint_pos(), sim.qvel[:, self._dof_adr]
        intervals = safe_intervals(
            q, qd, self.applied, self._limits, kp, kd, self._spec, self._dt, self._settles
        )
        safe = safe_target(targets, intervals)
        self.applied.copy_(safe)
        self.correction.copy_(safe - targets)
        change = self.correction.abs()
        outside = [((targets < low) | (targets > high)).float().mean() for low, high in intervals.values()]
        self._sums += torch.stack([(change > 0).float().mean(), change.mean(), *outside])
        self._steps += 1
        return safe

    def reset(self, mask: torch.Tensor) -> None:
        """After the envs of `mask` [N] were reset: their error e starts at 0."""
        self.applied.copy_(torch.where(mask[:, None], self._joint_pos(), self.applied))

    def log(self) -> dict[str, torch.Tensor]:
        """Since the last call, 0-d on the device: `Safety/intervention_rate`, the share of joint
        targets the filter changed; `Safety/mean_correction`, the mean |q*_safe − q*| (rad); and
        `Safety/outside_<constraint>`, the share of the policy's targets outside that constraint's
        interval (which barrier binds: a target may be outside several)."""
        means = self._sums / self._steps.clamp(min=1)
        self._sums.zero_()
        self._steps.zero_()
        names = ["intervention_rate", "mean_correction", *(f"outside_{c}" for c in SAFETY_CONSTRAINTS)]
        return {f"Safety/{name}": mean for name, mean in zip(names, means, strict=True)}
