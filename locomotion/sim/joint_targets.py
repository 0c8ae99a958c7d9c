"""Policy actions to PD joint targets: q* = q_default + action_scale · a, optionally delayed.

The PD law itself, τ = clip(kp (q* − q) − kd q̇, −τmax, τmax), runs inside MuJoCo as position
actuators (see `scene._add_pd_actuators`); this module only produces q*.
"""

from __future__ import annotations

import torch


class JointTargets:
    """Maps actions [N, nj] to PD targets [N, nj], delayed by 0..max_delay policy steps per env.

    Each env's delay is drawn uniformly from [min_delay, max_delay] at its reset, which models the
    latency of a real robot's control loop.
    """

    def __init__(
        self,
        default_pos: torch.Tensor,
        action_scale: float,
        num_envs: int,
        min_delay: int = 0,
        max_delay: int = 0,
        generator: torch.Generator | None = None,
    ):
        if not 0 <= min_delay <= max_delay:
            raise ValueError(f"Need 0 <= min_delay <= max_delay, got {min_delay}, {max_delay}")
        self.default_pos = default_pos  # [nj]
        self.action_scale = action_scale
        self.min_delay, self.max_delay = min_delay, max_delay
        self._generator = generator
        device = default_pos.device
        # [k+1, N, nj]: the targets of this step and the k before it, newest first. Shifted in place
        # (no Python-side index), so a captured step replays correctly.
        self._history = default_pos.expand(max_delay + 1, num_envs, -1).clone()
        self._delay = torch.full((num_envs,), min_delay, dtype=torch.long, device=device)
        self._envs = torch.arange(num_envs, device=device)

    def __call__(self, actions: torch.Tensor) -> torch.Tensor:
        """Targets q* [N, nj] for this policy step."""
        targets = self.default_pos + self.action_scale * actions
        if self.max_delay == 0:
            return targets
        self._history.copy_(torch.cat([targets[None], self._history[:-1]]))
        return self._history[self._delay, self._envs]

    def reset(self, mask: torch.Tensor) -> None:
        """Forget the queued targets of the envs in `mask` [N] and draw their new delays."""
        self._history.copy_(torch.where(mask[None, :, None], self.default_pos, self._history))
        delay = torch.randint(
            self.min_delay, self.max_delay + 1, mask.shape, device=mask.device, generator=self._generator
        )
        self._delay.copy_(torch.where(mask, delay, self._delay))
