"""N worlds of one scene, stepped together by MuJoCo Warp, with their state shared with torch.

The decimated step (all physics substeps of one policy step) and the masked reset are each captured
once in a graph (a CUDA graph on the GPU; Warp records one on the CPU too) and replayed. Their work
goes on torch's current CUDA stream, so it is ordered with the torch work around it without host
syncs; a recording `CapturedStep` (`locomotion.sim.capture`) replays them between its torch graphs.
"""

from __future__ import annotations

from collections.abc import Callable

import mujoco
import mujoco_warp as mjw
import numpy as np
import torch
import warp as wp

from locomotion.errors import UserInputError
from locomotion.sim.capture import recording, warp_stream
from locomotion.sim.device import resolve_device
from locomotion.sim.kernels import set_state
from locomotion.sim.scene import Scene

# Model fields with one copy per world, so that domain randomization can write them in place.
# body_subtreemass is derived from body_mass; every reset refreshes it (set_const's FIXED group).
# The invweight0 fields, which only scale constraint softness, keep their nominal values: their
# refresh (INERT0) costs as much as a whole decimated step, and resets happen at every step.
PER_WORLD_FIELDS = (
    "geom_friction",
    "body_mass",
    "body_ipos",
    "body_subtreemass",
    "actuator_gainprm",
    "actuator_biasprm",
)

_G = mujoco.mjtGeom
# Most contacts MuJoCo Warp makes for one geom pair; pairs not listed make at most 4.
_MAX_PAIR_CONTACTS = {
    frozenset({_G.mjGEOM_PLANE, _G.mjGEOM_SPHERE}): 1,
    frozenset({_G.mjGEOM_PLANE, _G.mjGEOM_ELLIPSOID}): 1,
    frozenset({_G.mjGEOM_PLANE, _G.mjGEOM_CAPSULE}): 2,
    frozenset({_G.mjGEOM_SPHERE}): 1,
    frozenset({_G.mjGEOM_SPHERE, _G.mjGEOM_CAPSULE}): 1,
    frozenset({_G.mjGEOM_SPHERE, _G.mjGEOM_BOX}): 1,
    frozenset({_G.mjGEOM_CAPSULE}): 2,
    frozenset({_G.mjGEOM_BOX}): 8,
}


class BatchedSim:
    """`num_worlds` copies of `scene`, each advanced `decimation` physics substeps per `step()`.

    Torch views, shared with Warp without copies (write them in place, never rebind them):
      qpos [N, nq], qvel [N, nv], ctrl [N, nu] (PD targets q*, rad, in descriptor joint order),
      xpos [N, nbody, 3], xquat [N, nbody, 4] (w, x, y, z), cvel [N, nbody, 6] (angular, linear,
      at the subtree COM), sensordata [N, nsensordata], actuator_force [N, nu] (N·m).
      Per-world model fields: geom_friction [N, ngeom, 3], body_mass [N, nbody],
      body_ipos [N, nbody, 3], actuator_gainprm / actuator_biasprm [N, nu, 10].

    After `step()` and `reset()`, xpos and xquat match qpos; sensordata and actuator_force come
    from the last substep's forward pass, one substep (dt) behind. Write body_mass or body_ipos
    before a reset: the reset refreshes the fields derived from them.

    `graph=False` launches the kernels one by one instead of replaying graphs (for debugging).
    """

    def __init__(
        self,
        scene: Scene,
        num_worlds: int,
        device: str | None = None,
        decimation: int = 4,
        graph: bool = True,
    ):
        if num_worlds < 1 or decimation < 1:
            raise UserInputError(
                "the number of worlds (--num-envs) and sim.decimation must be >= 1, "
                f"got {num_worlds}, {decimation}"
            )
        self.scene = scene
        self.num_worlds = num_worlds
        self.decimation = decimation
        self.device = resolve_device(device)
        mjm = scene.model
        with wp.ScopedDevice(self.device):
            self.model = mjw.put_model(mjm, batch_sizes=dict.fromkeys(PER_WORLD_FIELDS, num_worlds))
            # Overflow is reported per world through faults(), not printed from kernels.
            self.model.opt.warn_overflow = 0
            nconmax, njmax = buffer_sizes(mjm, self.model)
            self.data = mjw.make_data(mjm, nworld=num_worlds, nconmax=nconmax, njmax=njmax)
            self._reset_mask = wp.zeros(num_worlds, dtype=bool)
            self._reset_qpos = wp.zeros((num_worlds, mjm.nq), dtype=float)
            self._reset_qvel = wp.zeros((num_worlds, mjm.nv), dtype=float)
        self._make_views()
        self._cuda = self.device.startswith("cuda")
        self._step_graph = self._capture(self._substeps) if graph else None
        self._reset_graph = self._capture(self._masked_reset) if graph else None
        home = torch.as_tensor(scene.home_qpos, dtype=torch.float32, device=self.device)
        self.reset(torch.ones(num_worlds, dtype=torch.bool, device=self.device), home.expand(num_worlds, -1))

    def _make_views(self) -> None:
        # Created once, here, outside any torch.inference_mode(): views made inside it cannot be
        # written in place later.
        d, m = self.data, self.model
        self.qpos = wp.to_torch(d.qpos)
        self.qvel = wp.to_torch(d.qvel)
        self.ctrl = wp.to_torch(d.ctrl)
        self.xpos = wp.to_torch(d.xpos)
        self.xquat = wp.to_torch(d.xquat)
        self.cvel = wp.to_torch(d.cvel)
        self.sensordata = wp.to_torch(d.sensordata)
        self.actuator_force = wp.to_torch(d.actuator_force)
        self._overflow = wp.to_torch(d.overflow)
        self.geom_friction = wp.to_torch(m.geom_friction)
        self.body_mass = wp.to_torch(m.body_mass)
        self.body_ipos = wp.to_torch(m.body_ipos)
        self.actuator_gainprm = wp.to_torch(m.actuator_gainprm)
        self.actuator_biasprm = wp.to_torch(m.actuator_biasprm)
        self._reset_mask_t = wp.to_torch(self._reset_mask)
        self._reset_qpos_t = wp.to_torch(self._reset_qpos)
        self._reset_qvel_t = wp.to_torch(self._reset_qvel)

    # --- stepping -------------------------------------------------------------------------------

    def step(self) -> None:
        """Advance every world by `decimation` substeps, holding `ctrl` (the PD targets)."""
        self._run(self._step_graph, self._substeps)

    def reset(self, mask: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor | None = None) -> None:
        """Reset the worlds where `mask` [N] is true to `qpos` [N, nq] and `qvel` [N, nv] (default 0).

        Everything else in those worlds is cleared (contacts, warm start, forces), and their
        kinematics (xpos, xquat) are recomputed. Other worlds are untouched. The fields derived from
        body_mass are refreshed for every world.
        """
        self._reset_mask_t.copy_(mask)
        self._reset_qpos_t.copy_(qpos)
        if qvel is None:
            self._reset_qvel_t.zero_()
        else:
            self._reset_qvel_t.copy_(qvel)
        self._run(self._reset_graph, self._masked_reset)

    def faults(self) -> torch.Tensor:
        """[N] bool: worlds whose buffers overflowed or whose state is not finite."""
        finite = torch.isfinite(self.qpos).all(dim=1) & torch.isfinite(self.qvel).all(dim=1)
        return (self._overflow != 0) | ~finite

    def _substeps(self) -> None:
        # Sensors are read once per policy step, from the last substep: computing them in the others
        # would be overwritten unread (contact sensors' matching was 31 % of the simulator's GPU time).
        flags = self.model.opt.disableflags
        self.model.opt.disableflags = flags | mjw.DisableBit.SENSOR
        try:
            for _ in range(self.decimation - 1):
                mjw.step(self.model, self.data)
        finally:
            self.model.opt.disableflags = flags
        mjw.step(self.model, self.data)
        # mj_step leaves xpos/xquat at the state before its integration; bring them up to qpos.
        mjw.kinematics(self.model, self.data)

    def _masked_reset(self) -> None:
        mjw.set_const(self.model, self.data, groups=mjw.SetConstGroup.FIXED, restore=False)
        mjw.reset_data(self.model, self.data, reset=self._reset_mask)
        width = max(self.data.qpos.shape[1], self.data.qvel.shape[1])
        wp.launch(
            set_state,
            dim=(self.num_worlds, width),
            inputs=[self._reset_mask, self._reset_qpos, self._reset_qvel],
            outputs=[self.data.qpos, self.data.qvel],
        )
        mjw.kinematics(self.model, self.data)

    def _capture(self, fn: Callable[[], None]) -> wp.Graph:
        """Run `fn` once (which compiles its kernels), then record it as a graph. On CUDA both run on
        a stream of their own (graphs cannot be captured on torch's legacy default stream), ordered
        by a device synchronization: this happens once, at construction."""
        with wp.ScopedDevice(self.device):
            if self._cuda:
                torch.cuda.synchronize(self.device)
            fn()
            with wp.ScopedCapture(force_module_load=False) as capture:
                fn()
            if self._cuda:
                wp.synchronize_device(self.device)
        return capture.graph

    @torch.compiler.disable  # Warp's launches are opaque to torch.compile: a compiled step breaks here
    def _run(self, graph: wp.Graph | None, fn: Callable[[], None]) -> None:
        """Replay `graph` (or call `fn` without one) on torch's current stream; while a
        CapturedStep records, hand it the launch to replay in its place."""
        step = recording()
        if step is not None:
            step.between_graphs(lambda: self._run(graph, fn))
            return
        with wp.ScopedDevice(self.device):
            if not self._cuda:
                if graph is None:
                    fn()
                else:
                    wp.capture_launch(graph)
                return
            stream = warp_stream(torch.cuda.current_stream(self.device))
            with wp.ScopedStream(stream, sync_enter=False):
                if graph is None:
                    fn()
                else:
                    wp.capture_launch(graph, stream=stream)


def buffer_sizes(mjm: mujoco.MjModel, model: mjw.Model) -> tuple[int, int]:
    """Contacts and constraint rows per world, from the geom pairs that can collide (by contype and
    conaffinity, or as an explicit <pair> with its own condim).

    A pyramidal contact of dimension c takes 2 (c - 1) rows (1 row when frictionless); limited joints
    and joints with friction loss take one row each.
    """
    pairs = model.nxn_geom_pair_filtered.numpy()
    pair_ids = model.nxn_pairid_filtered.numpy()[:, 0]  # an explicit <pair>'s id, else negative
    nconmax, rows = 0, 0
    for (g1, g2), pair in zip(pairs, pair_ids, strict=True):
        n = _MAX_PAIR_CONTACTS.get(frozenset({mjm.geom_type[g1], mjm.geom_type[g2]}), 4)
        condim = int(mjm.pair_dim[pair] if pair >= 0 else max(mjm.geom_condim[g1], mjm.geom_condim[g2]))
        nconmax += n
        rows += n * (1 if condim == 1 else 2 * (condim - 1))
    rows += int(np.count_nonzero(mjm.jnt_limited)) + int(np.count_nonzero(mjm.dof_frictionloss))
    return max(nconmax, 1), max(rows, 1)
