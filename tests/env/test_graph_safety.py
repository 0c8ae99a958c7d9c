"""The env step replayed as a CUDA graph replays it (emulated on the CPU, see tests/graph_replay.py)
follows eager stepping exactly: through resets, falls, pushes, command resamples, action delays,
both curricula and the safety filter; and it never syncs the host."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import torch

from locomotion.config import load_task
from locomotion.env.env import LocomotionEnv
from tests.conftest import QUAD_TASK
from tests.graph_replay import NotCapturable, record

NUM_ENVS = 6
STEPS = 60


def busy(task_name: str):
    """The task with everything that happens now and then made to happen within a few steps
    (`go1-flat+safety`: go1-flat with the safety filter on, and the reward on its corrections)."""
    name, _, safety = task_name.partition("+")
    task = load_task(name, ("safety.enabled=true", "rewards.safety_correction.weight=-1") if safety else ())
    commands = dataclasses.replace(
        task.commands,
        resample_s=(0.1, 0.3),
        standing_fraction=0.3,
        curriculum=dataclasses.replace(task.commands.curriculum, enabled=True, threshold=0.0),
    )
    randomization = dataclasses.replace(task.randomization, push_interval_s=(0.05, 0.2))
    return dataclasses.replace(
        task,
        episode_length_s=0.4,
        commands=commands,
        randomization=randomization,
        sim=dataclasses.replace(task.sim, action_delay=(0, 2)),
    )


def outputs(env: LocomotionEnv, result) -> dict[str, torch.Tensor]:
    return {
        **{f"obs/{group}": obs.clone() for group, obs in result.obs.items()},
        "reward": result.reward.clone(),
        "terminated": result.terminated.clone(),
        "truncated": result.truncated.clone(),
        "qpos": env.sim.qpos.clone(),
        "command_ranges": env.commands.ranges.clone(),
    }


# the quad's task file reads its feet from foot geoms inside the calves (tests/robots/quad)
@pytest.mark.parametrize(
    "task_name",
    ["go1-flat", "g1-flat", "go1-rough", str(QUAD_TASK), "go1-flat+safety"],
    ids=lambda name: Path(name).stem,
)
def test_replayed_step_follows_eager_stepping_exactly(task_name):
    task = busy(task_name)
    eager = LocomotionEnv(task, NUM_ENVS, device="cpu", seed=3)
    graphed = LocomotionEnv(task, NUM_ENVS, device="cpu", seed=3)
    generator = torch.Generator().manual_seed(0)
    # large random actions, so that robots fall as well as time out
    actions = 3 * torch.randn(STEPS, NUM_ENVS, eager.num_actions, generator=generator)
    action = torch.zeros(NUM_ENVS, eager.num_actions)  # what the recorded step reads

    def step():
        return graphed.step(action)

    recording = result = None
    dones = terminations = 0
    for t in range(STEPS):
        expected = outputs(eager, eager.step(actions[t]))
        action.copy_(actions[t])
        if t < 2:  # warm-up, as CapturedStep does
            result = step()
        elif recording is None:
            recording, result = record(step)
        else:
            recording.replay()
        got = outputs(graphed, result)
        for key, value in expected.items():
            torch.testing.assert_close(got[key], value, rtol=0, atol=0, msg=f"{key} at step {t}")
        dones += int((expected["terminated"] | expected["truncated"]).sum())
        terminations += int(expected["terminated"].sum())
    assert dones > NUM_ENVS and terminations > 0  # resets, falls among them, were replayed
    assert eager.read_log() == graphed.read_log()


def test_the_replay_check_catches_state_kept_outside_tensors_and_host_syncs():
    """The check can fail: a rebound attribute freezes in a replay, and a host sync is refused."""

    class Counter:
        def __init__(self):
            self.total = torch.zeros(())

        def rebinding(self):
            self.total = self.total + 1  # carried state rebound: a graph keeps reading the old tensor

        def in_place(self):
            self.total += 1

    for method, expected in (("rebinding", 1.0), ("in_place", 3.0)):
        counter = Counter()
        recording, _ = record(getattr(counter, method))
        recording.replay()
        recording.replay()
        assert float(counter.total) == expected, method

    with pytest.raises(NotCapturable, match="host"):
        record(lambda: bool(torch.ones(()) > 0))
    with pytest.raises(NotCapturable, match="data-dependent"):
        record(lambda: torch.arange(4)[torch.arange(4) > 1])
