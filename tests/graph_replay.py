"""A CUDA graph's replay semantics, on the CPU: replay exactly the ops one call ran, on the same tensors.

A CUDA graph records the kernels of one call and replays them on the same memory, without running
any Python. `record(fn)` runs `fn` once under a TorchDispatchMode that notes every aten op with
the tensors it read and wrote, and notes the simulator's Warp launches in the same order;
`Recording.replay()` runs exactly those again. A step function that keeps state in Python values or
rebinds a tensor attribute instead of writing it in place therefore drifts from eager stepping here
as it would on a GPU. What a capture cannot contain fails the recording at once: host syncs
(`.item()`, `bool(t)`, `nonzero`), data-dependent shapes and host-to-device copies of fresh data.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any
from unittest import mock

import torch
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils._pytree import tree_flatten

from locomotion.sim.batched import BatchedSim

aten = torch.ops.aten
# Ops that read a device value on the host, or give a shape that depends on the data.
_NOT_CAPTURABLE = {
    aten._local_scalar_dense.default: "reads a device value on the host (.item(), bool(t), float(t))",
    aten.is_nonzero.default: "reads a device value on the host (bool(t))",
    aten.nonzero.default: "has a data-dependent shape (nonzero)",
    aten.masked_select.default: "has a data-dependent shape (masked_select)",
    aten.bincount.default: "has a data-dependent shape (bincount)",
    aten._unique2.default: "has a data-dependent shape (unique)",
    aten.lift_fresh.default: "copies new host data to the device (torch.tensor(...) in the step)",
}


class NotCapturable(RuntimeError):
    """The recorded call did something a CUDA graph cannot hold."""


class Recording:
    """The ops of one recorded call; `replay()` runs them again on the same tensors."""

    def __init__(self) -> None:
        self.ops: list[Callable[[], None]] = []

    def replay(self) -> None:
        with torch.no_grad():  # the kernels alone, backward passes among them: no autograd graph
            for op in self.ops:
                op()


def _tensors(tree: Any) -> list[torch.Tensor]:
    return [t for t in tree_flatten(tree)[0] if isinstance(t, torch.Tensor)]


def _replayable(func: Any, args: tuple, kwargs: dict, out: Any) -> Callable[[], None]:
    """Re-running `func` writes its results into the tensors the recorded call returned."""
    if func._schema.is_mutable:  # in place or out=: it writes its arguments itself
        return lambda: func(*args, **kwargs)
    recorded = _tensors(out)
    inputs = {t.untyped_storage().data_ptr() for t in _tensors((args, kwargs))}
    # A view stays a view of its input. (The schema cannot tell: `to` and `reshape` may copy.)
    if all(t.untyped_storage().data_ptr() in inputs for t in recorded):
        return lambda: None

    def run() -> None:
        for target, result in zip(recorded, _tensors(func(*args, **kwargs)), strict=True):
            target.copy_(result)

    return run


class _Recorder(TorchDispatchMode):
    def __init__(self, recording: Recording):
        super().__init__()
        self.recording = recording

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        kwargs = kwargs or {}
        if func in _NOT_CAPTURABLE:
            raise NotCapturable(f"{func} {_NOT_CAPTURABLE[func]}")
        if func in (aten.index.Tensor, aten.index_put_.default, aten.index_put.default):
            indices = args[1]
            if any(i is not None and i.dtype == torch.bool for i in indices):
                raise NotCapturable(f"{func} indexes with a boolean mask (a data-dependent shape)")
        out = func(*args, **kwargs)
        self.recording.ops.append(_replayable(func, args, kwargs, out))
        return out


def record(fn: Callable[[], Any]) -> tuple[Recording, Any]:
    """Run `fn` once, recording its torch ops and the Warp launches of every BatchedSim in order.
    Returns the recording and what `fn` returned (the tensors a replay overwrites)."""
    recording = Recording()
    run_warp = BatchedSim._run

    def recorded_run(sim: BatchedSim, graph, fn_: Callable[[], None]) -> None:
        run_warp(sim, graph, fn_)
        recording.ops.append(lambda: run_warp(sim, graph, fn_))

    with mock.patch.object(BatchedSim, "_run", recorded_run), _Recorder(recording):
        out = fn()
    return recording, out


class EmulatedStep:
    """`CapturedStep` with this module's CPU replay in place of a CUDA graph: eager for the first
    `warmup` calls, recorded on the next, replayed on every call after. Patch it in where the code
    under test builds its CapturedStep."""

    def __init__(
        self, fn: Callable[[], Any], device: str, generators=(), warmup: int = 2, enabled=True, remedy=""
    ):
        self._fn, self._warmup, self._calls = fn, warmup, 0
        self._recording: Recording | None = None
        self._out: Any = None
        self.enabled = enabled

    @property
    def captured(self) -> bool:
        return self._recording is not None

    def __call__(self) -> Any:
        if not self.enabled:
            return self._fn()
        if self._recording is not None:
            self._recording.replay()
            return self._out
        if self._calls < self._warmup:
            self._calls += 1
            return self._fn()
        self._recording, self._out = record(self._fn)
        return self._out
