"""Physics and policy-step throughput of the batched simulator, for `locomotion bench`, with zero
actions (the default pose held) or random ones."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from locomotion.robot import RobotDescriptor
from locomotion.sim.batched import BatchedSim
from locomotion.sim.device import device_clock
from locomotion.sim.joint_targets import JointTargets
from locomotion.sim.scene import build_scene


@dataclass(frozen=True)
class BenchResult:
    robot: str
    policy: str  # zero or random
    device: str
    num_envs: int
    steps: int
    decimation: int
    policy_dt: float  # s per policy step
    seconds: float

    @property
    def env_steps_per_s(self) -> float:
        return self.num_envs * self.steps / self.seconds

    @property
    def physics_steps_per_s(self) -> float:
        return self.env_steps_per_s * self.decimation


def time_sim(sim: BatchedSim, steps: int, action_range: float, warmup: int = 10, seed: int = 0) -> float:
    """Seconds for `steps` policy steps with actions uniform in ±action_range, after a warm-up."""
    scene = sim.scene
    default = torch.as_tensor(scene.joints.default_pos, dtype=torch.float32, device=sim.device)
    targets = JointTargets(default, scene.robot.action_scale, sim.num_worlds)
    generator = torch.Generator(device=sim.device).manual_seed(seed)
    actions = torch.empty(sim.num_worlds, len(default), device=sim.device)

    def policy_step() -> None:
        actions.uniform_(-action_range, action_range, generator=generator)
        sim.ctrl.copy_(targets(actions))
        sim.step()

    for _ in range(warmup):
        policy_step()
    start = device_clock(sim.device)
    for _ in range(steps):
        policy_step()
    return device_clock(sim.device) - start


def run_bench(
    robot: RobotDescriptor,
    num_envs: int,
    steps: int,
    device: str | None,
    decimation: int = 4,
    policy: str = "random",
) -> BenchResult:
    """`policy` zero: actions 0; random: uniform in ±1 (× action_scale) each step."""
    sim = BatchedSim(build_scene(robot), num_envs, device=device, decimation=decimation)
    seconds = time_sim(sim, steps, action_range=0.0 if policy == "zero" else 1.0)
    policy_dt = float(sim.scene.model.opt.timestep) * decimation
    return BenchResult(robot.name, policy, sim.device, num_envs, steps, decimation, policy_dt, seconds)
