"""A `LocomotionEnv` driven by a policy, seen through the viewer's `LiveSource` protocol; `watch` serves it.

This is the one viewer module that knows the env; the viewers themselves read only the protocol.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from locomotion.config import TaskConfig, for_play
from locomotion.env.env import LocomotionEnv
from locomotion.policy import Policy, policy_for
from locomotion.rollout import Frame, Recorder, env_frame
from locomotion.viewer.live import LiveViewer
from locomotion.viewer.server import check_bindable, start_server


class EnvSource:
    """Steps `env` with `policy`; each step also goes to `recorder` when one is given."""

    def __init__(self, env: LocomotionEnv, policy: Policy, recorder: Recorder | None = None):
        self._env = env
        self._policy = policy
        self._recorder = recorder
        self.scene_xml = env.sim.scene.xml
        self.policy_dt = env.step_dt
        self.num_robots = env.num_envs
        self.reward_names = list(env.rewards.names)
        self.foot_names = list(env.sim.scene.robot.feet)
        self.command_ranges = env.commands.ranges.cpu().numpy().copy()
        self.terrain_heights = env.terrain_record()[0]

    def frame(self) -> Frame:
        return env_frame(self._env)

    def step(self) -> None:
        result = self._env.step(self._policy(self._env.obs))
        if self._recorder is not None:
            self._recorder.add(result)

    def reset(self) -> None:
        self._env.reset()

    def hold_command(self, robot: int, command: np.ndarray) -> None:
        value = torch.as_tensor(command, dtype=torch.float32, device=self._env.device)
        self._env.commands.hold(self._only(robot), value)

    def release_command(self, robot: int) -> None:
        self._env.commands.release(self._only(robot))

    def _only(self, robot: int) -> torch.Tensor:
        """[N] bool mask of one env."""
        mask = torch.zeros(self.num_robots, dtype=torch.bool, device=self._env.device)
        mask[robot] = True
        return mask


def watch(
    task: TaskConfig,
    checkpoint: Path | str,
    num_envs: int,
    device: str,
    host: str,
    port: int,
    record: Path | None,
) -> None:
    """Serve the live viewer of `checkpoint`'s policy (or a `NO_NETWORK` one) in `num_envs` play envs
    until Ctrl-C; then write what was watched to `record`, when given."""
    check_bindable(host, port)  # before the env is built: a busy port fails at once
    if device == "cpu":
        # Small MLP batches on a few cores: torch's intra-op threads contend with Warp's and make a
        # step about 8× slower (34 ms vs 4 ms at 4 envs on 2 cores), too slow for real time.
        torch.set_num_threads(1)
    env = LocomotionEnv(for_play(task), num_envs, device=device, seed=0)
    recorder = Recorder(env, str(checkpoint)) if record else None
    source = EnvSource(env, policy_for(checkpoint, env), recorder)
    server = start_server(host, port)
    try:
        print(f"play {task.name}  checkpoint {checkpoint}  robots {num_envs}")
        print(f"  viewer at http://{host}:{server.get_port()}  (Ctrl-C stops)")
        LiveViewer(source, server).run()
    finally:
        server.stop()
        if record is not None and recorder is not None and len(recorder):
            recorder.rollout().save(record)
            print(f"  recorded       {record}")
