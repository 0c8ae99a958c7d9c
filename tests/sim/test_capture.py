"""CapturedStep on CUDA: the env step replayed from CUDA graphs gives what eager stepping gives, and
neither it nor the training rollout waits for the GPU. (The CPU has no CUDA graphs; there the
replay semantics are checked exactly by tests/env/test_graph_safety.py.)"""

from __future__ import annotations

import dataclasses
import gc

import pytest
import torch
import warp as wp

from locomotion.env.env import LocomotionEnv
from locomotion.errors import UserInputError
from locomotion.sim.capture import CapturedStep, warp_stream
from locomotion.train.on_policy import OnPolicyRunner
from locomotion.train.vecenv import RslRlVecEnv
from tests.env.test_graph_safety import busy

cuda = pytest.mark.skipif(not torch.cuda.is_available(), reason="CUDA graphs need a GPU")
NUM_ENVS = 64
STEPS = 200


def test_on_the_cpu_every_call_is_eager():
    calls = []
    step = CapturedStep(lambda: calls.append(1), "cpu")
    for _ in range(4):
        step()
    assert len(calls) == 4 and not step.captured


@cuda
@pytest.mark.parametrize(
    ("remedy", "ending"), [({}, "; run it with --eager"), ({"remedy": "set x=false"}, "; set x=false")]
)
def test_a_step_that_cannot_be_captured_says_so_and_ends_its_captures(remedy, ending):
    generator = torch.Generator("cuda")

    def step_that_reads_back() -> float:  # a host read: not capturable
        return (
            (torch.randn(4, device="cuda") + torch.randn(4, device="cuda", generator=generator)).sum().item()
        )

    step = CapturedStep(step_that_reads_back, "cuda", [generator], warmup=0, **remedy)
    with pytest.raises(UserInputError, match="cannot be captured as a CUDA graph") as error:
        step()
    assert str(error.value).endswith(ending) and "\n" not in str(error.value)
    assert not step.captured
    torch.cuda.synchronize()  # forbidden while a capture is open
    assert not wp.get_device("cuda").is_capturing  # nor does Warp think one is (it would defer frees)
    torch.randn(4, device="cuda") + torch.randn(4, device="cuda", generator=generator)  # both draw again


@cuda
def test_any_error_while_recording_ends_the_captures_and_is_raised_as_it_was():
    gc_enabled = []

    def step_that_fails():
        gc_enabled.append(gc.isenabled())
        raise ValueError("bad setting")

    step = CapturedStep(step_that_fails, "cuda", warmup=0)
    with pytest.raises(ValueError, match="bad setting"):
        step()
    assert gc_enabled == [False] and gc.isenabled()  # no collection inside the capture, and back on
    torch.cuda.synchronize()
    assert not step.captured and not wp.get_device("cuda").is_capturing


@cuda
def test_a_torch_stream_has_one_warp_wrapper():
    stream = torch.cuda.Stream()
    assert warp_stream(stream) is warp_stream(stream)


@cuda
def test_warp_memory_freed_while_recording_does_not_break_the_capture():
    x = torch.ones(4, device="cuda")
    doomed = [wp.zeros(1024, device="cuda")]

    def step_that_frees():
        doomed.clear()  # Warp frees the array here, in the middle of the capture
        return x * 2

    step = CapturedStep(step_that_frees, "cuda", warmup=0)
    assert torch.equal(step(), 2 * x) and step.captured
    assert torch.equal(step(), 2 * x)  # and replays


def _tensors(obj, path="", seen=None):
    """Every tensor reachable from `obj` through attributes, dicts, lists and tuples, by path."""
    seen = set() if seen is None else seen
    if id(obj) in seen:
        return {}
    seen.add(id(obj))
    if isinstance(obj, torch.Tensor):
        return {path: obj}
    if isinstance(obj, dict):
        items = obj.items()
    elif isinstance(obj, list | tuple):
        items = enumerate(obj)
    elif hasattr(obj, "__dict__") and type(obj).__module__.startswith("locomotion"):
        items = vars(obj).items()
    else:
        return {}
    found = {}
    for key, value in items:
        found |= _tensors(value, f"{path}.{key}", seen)
    return found


def _copy_sim_data(src, dst) -> None:
    """Every Warp array of one mujoco_warp Data (nested structs too) into another's."""
    for field in dataclasses.fields(src):
        value = getattr(src, field.name)
        if isinstance(value, wp.array):
            wp.copy(getattr(dst, field.name), value)
        elif dataclasses.is_dataclass(value):
            _copy_sim_data(value, getattr(dst, field.name))


def copy_state(src: LocomotionEnv, dst: LocomotionEnv) -> None:
    """Make `dst` (built from the same config) continue exactly where `src` is: physics, env
    tensors and random generator, all written in place."""
    _copy_sim_data(src.sim.data, dst.sim.data)
    dst_tensors = _tensors(dst)
    for path, tensor in _tensors(src).items():
        dst_tensors[path].copy_(tensor)
    dst.generator.set_state(src.generator.get_state())


def assert_steps_match(got, expected, env: LocomotionEnv, reference: LocomotionEnv, t: int, tol: float):
    """Step `t`'s results and next state in `env` against `reference`'s: observations within `tol`,
    rewards and joint positions within a tenth of it, terminations and truncations exactly."""
    for group, obs in expected.obs.items():
        torch.testing.assert_close(got.obs[group], obs, atol=tol, rtol=tol, msg=f"{group} at {t}")
    torch.testing.assert_close(got.reward, expected.reward, atol=tol / 10, rtol=tol, msg=f"reward at {t}")
    assert torch.equal(got.terminated, expected.terminated), t
    assert torch.equal(got.truncated, expected.truncated), t
    torch.testing.assert_close(env.sim.qpos, reference.sim.qpos, atol=tol / 10, rtol=0, msg=f"qpos at {t}")


@cuda
@pytest.mark.parametrize("compiled", [False, True], ids=["eager-torch", "sim.compile"])
def test_captured_env_step_matches_eager_from_the_same_state(compiled):
    """Each step starts both envs from the same state; the graph's step must then give the eager
    step's observations, rewards, resets and next state (up to the GPU contact solver's float-sum
    order, which differs between any two runs). With `sim.compile`, the graph records the step's
    compiled kernels."""
    task = busy("go1-flat")
    eager = LocomotionEnv(task, NUM_ENVS, device="cuda", seed=3)
    graphed_task = dataclasses.replace(task, sim=dataclasses.replace(task.sim, compile=compiled))
    graphed = LocomotionEnv(graphed_task, NUM_ENVS, device="cuda", seed=3)
    action = torch.zeros(NUM_ENVS, eager.num_actions, device="cuda")
    step = CapturedStep(lambda: graphed.step(action), "cuda", [graphed.generator])
    generator = torch.Generator(device="cuda").manual_seed(0)
    dones = 0
    for t in range(STEPS):
        action.copy_(3 * torch.randn(action.shape, device="cuda", generator=generator))
        copy_state(eager, graphed)
        expected = eager.step(action)
        got = step()
        assert step.captured == (t >= 2)
        assert_steps_match(got, expected, graphed, eager, t, tol=1e-3)
        dones += int((expected.terminated | expected.truncated).sum())
    assert step.captured and dones > NUM_ENVS  # the graph replayed resets as well as steps


@cuda
@pytest.mark.parametrize("graph", [True, False])
def test_rollouts_and_env_steps_never_sync_the_host(graph, tmp_path):
    env = LocomotionEnv(busy("go1-flat"), NUM_ENVS, device="cuda", seed=0)
    runner = OnPolicyRunner(RslRlVecEnv(env), tmp_path, "cuda:0", deadline=None, graph=graph)
    steps_per_rollout = runner.cfg["num_steps_per_env"]
    actions = torch.zeros(NUM_ENVS, env.num_actions, device="cuda")
    with torch.inference_mode():
        for _ in range(3):  # warm-up calls (lazily made buffers) and, with a graph, its capture
            runner.policy_step()
        torch.cuda.synchronize()
        torch.cuda.set_sync_debug_mode("error")
        try:
            for _ in range(100):
                env.step(actions)
            for _ in range(4):
                runner.alg.storage.clear()
                for _ in range(steps_per_rollout):
                    runner.policy_step()
        finally:
            torch.cuda.set_sync_debug_mode("default")
    assert runner.policy_step.captured == graph
