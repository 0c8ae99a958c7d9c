"""`sim.compile`: the env step with its torch work compiled gives what the eager step gives."""

from __future__ import annotations

import dataclasses

import pytest
import torch
import torch._inductor.compile_fx
from torch._dynamo.utils import counters

from locomotion.config import load_task
from locomotion.env.env import LocomotionEnv
from locomotion.errors import DeviceError
from tests.env.test_graph_safety import busy
from tests.sim.test_capture import assert_steps_match, copy_state

NUM_ENVS = 16


def test_compiled_step_matches_eager_from_the_same_state(monkeypatch):
    """Each step starts both envs from the same state: resets, randomization, pushes, commands, the
    safety filter and the curriculum all run within the steps, compiled and eager."""
    task = busy("go1-flat+safety")
    eager = LocomotionEnv(task, NUM_ENVS, device="cpu", seed=3)
    compiled = LocomotionEnv(
        dataclasses.replace(task, sim=dataclasses.replace(task.sim, compile=True)),
        NUM_ENVS,
        device="cpu",
        seed=3,
    )
    generator = torch.Generator().manual_seed(0)
    counters.clear()
    dones = 0
    for t in range(40):
        # the first two steps compile (the second for the managers' first-call checks); a CUDA graph
        # records the third, which must then not compile again
        monkeypatch.setattr(torch._dynamo.config, "error_on_recompile", t >= 2)
        action = 3 * torch.randn(NUM_ENVS, eager.num_actions, generator=generator)
        copy_state(eager, compiled)
        expected = eager.step(action)
        got = compiled.step(action)
        assert_steps_match(got, expected, compiled, eager, t, tol=1e-4)
        dones += int((expected.terminated | expected.truncated).sum())
    assert dones > NUM_ENVS  # resets ran
    assert counters["stats"]["unique_graphs"] > 0  # Dynamo did compile the step


def test_a_step_that_cannot_be_compiled_says_so_and_names_the_setting(monkeypatch):
    def no_compiler(*args, **kwargs):
        raise RuntimeError("no C++ compiler found\nmore detail")

    torch._dynamo.reset()  # forget the steps compiled above, so that this one compiles
    monkeypatch.setattr(torch._inductor.compile_fx, "compile_fx", no_compiler)
    env = LocomotionEnv(load_task("go1-flat", ("sim.compile=true",)), 2, device="cpu")
    with pytest.raises(DeviceError) as error:
        env.step(torch.zeros(2, env.num_actions))
    assert str(error.value) == (
        "sim.compile: torch.compile cannot compile the step on cpu (RuntimeError: no C++ compiler "
        "found); set sim.compile=false"
    )
