"""Policies from checkpoints: the trained actor, rebuilt from the checkpoint's own description; and
the two policies without a network (`--policy zero|random`) that check a new robot."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, Union, cast

import torch

from locomotion.algos import algorithm
from locomotion.errors import UserInputError
from locomotion.policy_spec import check_fits, env_spec
from locomotion.train.checkpoint import CheckpointMeta, load_checkpoint

if TYPE_CHECKING:  # tensordict loads with the env or a learner, not where a checkpoint is read
    from rsl_rl.models import MLPModel
    from tensordict import TensorDict

    from locomotion.algos.common import PlayPolicy
    from locomotion.env.env import LocomotionEnv

Policy = Callable[["TensorDict"], torch.Tensor]
PlayActor = Union["MLPModel", "PlayPolicy"]  # what the algorithms' `play_actor` make (PPO's, the others')
_BUNDLED = Path(__file__).resolve().parent / "policies"
# zero: every action 0, so PD holds the default pose; random: uniform in ±1 (× action_scale) each step
NO_NETWORK = ("zero", "random")


def bundled_policy(task_name: str) -> Path:
    """The pretrained policy shipped for `task_name` (`locomotion/policies/<task>.pt`)."""
    path = _BUNDLED / f"{task_name}.pt"
    if not path.is_file():
        raise UserInputError(f"No bundled policy for task {task_name!r}: pass --checkpoint PATH")
    return path


def build_actor(checkpoint: dict[str, Any], obs: TensorDict, num_actions: int) -> PlayActor:
    """The checkpoint's actor network, with its weights and observation normalizer loaded: obs groups
    -> deterministic actions, with `as_onnx` and `as_jit` for export (its algorithm's `play_actor`)."""
    meta: CheckpointMeta = checkpoint["meta"]
    entry, task = algorithm(meta.algo, kind="policy type"), meta.task
    expected = meta.obs_sizes["policy"]
    if obs["policy"].shape[1] != expected:
        raise UserInputError(
            f"The checkpoint's policy reads {expected} observations, this task gives {obs['policy'].shape[1]}"
        )
    try:
        actor = entry.load().play_actor(
            task, entry.settings(task), obs, num_actions, checkpoint["actor_state_dict"]
        )
    except RuntimeError as e:  # load_state_dict's: missing, unexpected or misshapen weights
        raise UserInputError(f"The checkpoint's actor does not fit: {str(e).splitlines()[0]}") from None
    return cast("PlayActor", actor.eval())


def policy_for(source: Path | str, env: LocomotionEnv) -> Policy:
    """A checkpoint's policy (`load_policy`), or one of `NO_NETWORK` by name."""
    if source not in NO_NETWORK:
        return load_policy(Path(source), env)
    actions = torch.zeros(env.num_envs, env.num_actions, device=env.device)  # [N, nj]
    if source == "zero":
        return lambda observations: actions
    return lambda observations: actions.uniform_(-1.0, 1.0, generator=env.generator)


def load_policy(path: Path, env: LocomotionEnv) -> Policy:
    """A deterministic policy obs -> actions [N, nj] for `env` from the checkpoint at `path`.

    The checkpoint's `PolicySpec` must fit the env's: the same joints and default pose, observation
    terms (sizes, scales, clips, history), action scale and policy period."""
    checkpoint = load_checkpoint(path)
    meta: CheckpointMeta = checkpoint["meta"]
    check_fits(meta.spec, env_spec(env, meta.algo))
    actor = build_actor(checkpoint, env.obs, env.num_actions).to(env.device)

    def policy(observations: TensorDict) -> torch.Tensor:
        with torch.inference_mode():
            return actor(observations)

    return policy
