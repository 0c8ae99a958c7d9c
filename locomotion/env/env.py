"""The velocity-tracking environment: N robots, each asked to follow a velocity command."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDict

from locomotion.config import TaskConfig
from locomotion.env.commands import VelocityCommand
from locomotion.env.managers import EpisodeLog, ObservationManager, RewardManager, TerminationManager
from locomotion.env.randomization import Randomizer
from locomotion.env.state import RobotState
from locomotion.errors import DeviceError, first_line
from locomotion.robot import load_robot
from locomotion.rotations import yaw
from locomotion.sim.batched import BatchedSim
from locomotion.sim.joint_targets import JointTargets
from locomotion.sim.safety import SafetyFilter
from locomotion.sim.scene import build_scene
from locomotion.terrain.curriculum import TerrainCurriculum
from locomotion.terrain.grid import generate
from locomotion.terrain.heightmap import HeightMap


@dataclass
class StepResult:
    """One policy step of every env.

    `terminated` (a fall: no bootstrap) and `truncated` (the time limit, or a faulted world that was
    reset: bootstrap from the value) are kept apart. Observations of done envs are their new
    episode's first (their episodes' last: `LocomotionEnv.final_obs`, with `final_observations`).
    """

    obs: TensorDict  # groups of [N, d]
    reward: torch.Tensor  # [N]
    terminated: torch.Tensor  # [N] bool
    truncated: torch.Tensor  # [N] bool


class LocomotionEnv:
    """Composes the simulator with commands, terms and randomization; holds no term logic itself.

    Terms read: `state` (RobotState), `commands` (VelocityCommand), `actions` and `last_actions`
    [N, nj], `terminated` [N], `step_dt`, and `ground_height(xy)`.

    A step never waits for the device: resets go by masks (every step runs the reset, for the envs
    that are done), and the logs add up on the device until `read_log()`. State carried between
    steps is written in place, so the step can be replayed as a CUDA graph
    (`locomotion.sim.capture`).
    """

    def __init__(
        self,
        cfg: TaskConfig,
        num_envs: int,
        device: str | None = None,
        seed: int = 0,
        final_observations: bool = False,
    ):
        self.cfg = cfg
        # With `final_observations`, each step also keeps `final_obs`: every env's observations
        # before the resets (an ended episode's last), without noise and before the step's command
        # update; a faulted world's are the step's first (its state is not finite).
        self.final_observations = final_observations
        self.final_obs: TensorDict | None = None
        self.num_envs = num_envs
        terrain = generate(cfg.terrain) if cfg.terrain.kind == "grid" else None
        scene = build_scene(load_robot(cfg.robot), dt=cfg.sim.dt, terrain=terrain)
        self.sim = BatchedSim(scene, num_envs, device=device, decimation=cfg.sim.decimation)
        self.device = self.sim.device
        self.step_dt = cfg.policy_dt
        self.max_episode_steps = cfg.max_episode_steps
        self.generator = torch.Generator(device=self.device).manual_seed(seed)

        self.state = RobotState(self.sim, self.step_dt)
        num_joints = len(scene.joints.names)
        self.num_actions = num_joints
        self.targets = JointTargets(
            self.state.default_joint_pos,
            scene.robot.action_scale,
            num_envs,
            *cfg.sim.action_delay,
            generator=self.generator,
        )
        # the PD targets' safety filter ([safety]), or None when it is off
        self.safety = SafetyFilter(cfg.safety, self.sim, self.step_dt) if cfg.safety.enabled else None
        self.actions = torch.zeros(num_envs, num_joints, device=self.device)
        self.last_actions = torch.zeros_like(self.actions)
        self.terminated = torch.zeros(num_envs, dtype=torch.bool, device=self.device)
        self.episode_length = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self.nan_resets = torch.zeros((), dtype=torch.long, device=self.device)
        self.origins = torch.zeros(num_envs, 3, device=self.device)  # spawn point of each env's tile
        self.heightmap = HeightMap(terrain, self.device) if terrain else None
        self.terrain_curriculum = (
            TerrainCurriculum(terrain, cfg.terrain, num_envs, self.device, self.generator)
            if terrain
            else None
        )

        self.commands = VelocityCommand(cfg.commands, num_envs, self.device, self.generator)
        self.randomizer = Randomizer(cfg.randomization, self.sim, self.generator)
        self.rewards = RewardManager(cfg.rewards, self, cfg.only_positive_rewards)
        self.terminations = TerminationManager(cfg.terminations, self)
        self.episode_log = EpisodeLog(
            [f"Episode_Reward/{name}" for name in self.rewards.names]
            + [f"Episode_Termination/{name}" for name in self.terminations.names],
            self.device,
        )
        everyone = torch.ones(num_envs, dtype=torch.bool, device=self.device)
        self._reset(everyone)
        self.observations = ObservationManager(cfg.observations, self, self.generator)
        self.obs = self.observations.compute(self, everyone)
        self._step = self._eager_step
        if cfg.sim.compile:  # fallback_random: torch's own generators draw, as in eager, not inductor's
            self._step = torch.compile(self._eager_step, options={"fallback_random": True})

    def ground_height(self, xy: torch.Tensor) -> torch.Tensor:
        """Ground height [...] under points xy [..., 2]: the terrain's, or 0 on the flat plane."""
        return self.heightmap.sample(xy) if self.heightmap else torch.zeros_like(xy[..., 0])

    def terrain_record(self) -> tuple[np.ndarray, np.ndarray]:
        """The terrain for rollout files: heights [rows, cols] m, and [x, y, resolution] (float32) with
        (x, y) the origin of sample [0, 0] in m; both empty when flat."""
        terrain = self.sim.scene.terrain
        if terrain is None:
            return np.zeros((0, 0), np.float32), np.zeros(0, np.float32)
        return terrain.heights, np.array([*terrain.origin, terrain.resolution], np.float32)

    def curriculum_state(self) -> dict[str, torch.Tensor]:
        """What the curricula reached, for checkpoints: the command ranges and the terrain levels."""
        state = {"command_ranges": self.commands.ranges.clone()}
        if self.terrain_curriculum is not None:
            state["terrain_levels"] = self.terrain_curriculum.level.clone()
        return state

    def load_curriculum_state(self, state: dict[str, torch.Tensor]) -> None:
        """Continue the curricula of a checkpoint, then respawn every robot on its tile."""
        self.commands.ranges.copy_(state["command_ranges"])
        if self.terrain_curriculum is not None:
            self.terrain_curriculum.restore(state["terrain_levels"])
        self.reset()

    def reset(self, mask: torch.Tensor | None = None) -> TensorDict:
        """Start new episodes in the envs of `mask` (all by default); returns the observations."""
        mask = torch.ones(self.num_envs, dtype=torch.bool, device=self.device) if mask is None else mask
        self._reset(mask)
        self.obs = self.observations.compute(self, mask)
        return self.obs

    def step(self, actions: torch.Tensor) -> StepResult:
        """Advance every env by one policy step.

        Order: actions → PD targets (through the safety filter, when on) → decimated PD physics →
        faults → terminations → rewards → resets (with randomization) → commands and pushes →
        observations. With `sim.compile`, its torch work runs compiled (compiled at the first two
        calls, before any CUDA graph records it).
        """
        try:
            return self._step(actions)
        except torch._dynamo.exc.BackendCompilerFailed as e:  # raised while compiling only
            cause = e.inner_exception
            raise DeviceError(
                f"sim.compile: torch.compile cannot compile the step on {self.device} "
                f"({type(cause).__name__}: {first_line(cause)}); set sim.compile=false"
            ) from e

    def _eager_step(self, actions: torch.Tensor) -> StepResult:
        self.last_actions.copy_(self.actions)
        self.actions.copy_(actions)
        targets = self.targets(self.actions)
        self.sim.ctrl.copy_(targets if self.safety is None else self.safety(targets))
        self.sim.step()
        self.episode_length += 1

        # NaN or overflowed worlds: reset below and counted; they end as timeouts with 0 reward
        faults = self.sim.faults()
        self.state.update()
        self.terminated = self.terminations.compute(self) & ~faults
        truncated = (self.episode_length >= self.max_episode_steps) | faults
        reward = self.rewards.compute(self, valid=~faults)
        self.state.end_step()

        done = self.terminated | truncated
        if self.final_observations:
            last = self.observations.peek(self)
            finite = {
                group: torch.where(faults[:, None], self.obs[group], last[group])
                for group in self.cfg.observations
            }
            self.final_obs = TensorDict(finite, batch_size=[self.num_envs])
        self._reset(done)
        self.nan_resets += faults.sum()

        self.commands.update(self.step_dt, yaw(self.state.base_quat))
        self.randomizer.push(self.step_dt)
        self.obs = self.observations.compute(self, done)
        return StepResult(self.obs, reward, self.terminated, truncated)

    def read_log(self) -> dict[str, float]:
        """The namespaced scalars to log, copied to the host: `Episode_Reward/<term>` (per second) and
        `Episode_Termination/<term>` (share of episodes), means over the episodes that ended since
        the last call; `Perf/nan_resets` (faulted worlds reset so far); `Curriculum/*`; `Safety/*`
        (the safety filter's interventions since the last call, when it is on)."""
        state = {"Perf/nan_resets": self.nan_resets.float()}
        if self.safety is not None:
            state |= self.safety.log()
        if self.terrain_curriculum is not None:
            state |= self.terrain_curriculum.log()
        values = torch.stack(list(state.values())).tolist()  # one copy to the host
        return self.episode_log.read() | dict(zip(state, values, strict=True))

    def _reset(self, mask: torch.Tensor) -> None:
        """Start new episodes in the envs of `mask` [N], logging the episodes that ran."""
        ended = mask & (self.episode_length > 0)
        rewards = self.rewards.reset(mask) / self.cfg.episode_length_s  # [K] per second, summed
        terminations = self.terminations.reset(mask)
        count = ended.sum()
        self.episode_log.add(torch.cat([rewards, terminations.float()]), count)
        if self.cfg.commands.curriculum.enabled:
            judge = self.rewards.names.index(self.cfg.commands.curriculum.reward)
            tracking = rewards[judge] / count.clamp(min=1)
            self._command_curriculum(tracking, count > 0)
        if self.terrain_curriculum is not None:
            self._terrain_curriculum(mask, ended)
        self.randomizer.on_reset(mask)
        qpos, qvel = self.randomizer.start_state(self.origins)
        self.sim.reset(mask, qpos, qvel)
        self.state.reset(mask)
        self.targets.reset(mask)
        if self.safety is not None:
            self.safety.reset(mask)
        self.actions.masked_fill_(mask[:, None], 0.0)
        self.last_actions.masked_fill_(mask[:, None], 0.0)
        self.episode_length.masked_fill_(mask, 0)
        self.commands.resample(mask)

    def _terrain_curriculum(self, mask: torch.Tensor, ended: torch.Tensor) -> None:
        """Move the levels of envs whose episodes ended, by distance walked, and pick the tiles'
        origins of the envs in `mask`."""
        walked = (self.state.base_pos[:, :2] - self.origins[:, :2]).norm(dim=1)
        commanded = self.commands.value[:, :2].norm(dim=1) * self.cfg.episode_length_s
        curriculum = self.terrain_curriculum
        assert curriculum is not None, "called on terrain tasks only"
        curriculum.update(ended, walked, commanded)
        self.origins.copy_(torch.where(mask[:, None], curriculum.origins(), self.origins))

    def _command_curriculum(self, tracking_per_s: torch.Tensor, any_ended: torch.Tensor) -> None:
        """Widen the vx range once closed episodes earn `threshold` of the maximum of the reward term
        that `commands.curriculum.reward` names."""
        curriculum = self.cfg.commands.curriculum
        best = self.cfg.rewards[curriculum.reward].weight  # per second, when tracking is perfect
        self.commands.widen(any_ended & (tracking_per_s > curriculum.threshold * best))
