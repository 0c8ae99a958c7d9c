"""What the live viewer reads from a running simulation, and the few things it may ask of it.

The viewer depends on this protocol, not on `LocomotionEnv`: anything with these members can be
watched (tests use a stand-in). Only the viewer's sim loop calls the methods; GUI callbacks never do.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from locomotion.rollout import Frame


class LiveSource(Protocol):
    """R robots stepped together at `policy_dt`, each following a velocity command."""

    scene_xml: str  # MJCF of one robot's scene: the viewer builds its meshes from it
    policy_dt: float  # seconds per step
    num_robots: int
    reward_names: list[str]  # [K], the order of Frame.rewards
    foot_names: list[str]  # [F] the feet (bodies, geoms or sites), the order of Frame.foot_contact
    command_ranges: np.ndarray  # [3, 2] low, high of vx (m/s), vy (m/s), yaw rate (rad/s)
    terrain_heights: np.ndarray  # [rows, cols] m of a heightfield floor; empty on flat ground

    def frame(self) -> Frame:
        """The current state of every robot."""
        ...

    def step(self) -> None:
        """Advance every robot by one policy step."""
        ...

    def reset(self) -> None:
        """Start new episodes for every robot."""
        ...

    def hold_command(self, robot: int, command: np.ndarray) -> None:
        """Pin `robot`'s command to `command` [3] (vx, vy, yaw rate) until released."""
        ...

    def release_command(self, robot: int) -> None:
        """Give `robot` back to the task's own command sampling."""
        ...
