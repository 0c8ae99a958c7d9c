"""A whole step of torch and Warp work replayed from CUDA graphs, instead of launched from Python.

Our torch side is launch-bound: a policy step is hundreds of small kernels, each costing host time
to launch. `CapturedStep` records the step once and then replays it with a handful of launches:
the torch work as CUDA graphs (torch's capture), and between them the simulator's own Warp graphs
(the decimated physics, the masked reset), launched where the step called them.

The Warp graphs stay apart from torch's because mujoco_warp's solver loop is a conditional graph
node, which Warp builds by pausing a capture and resuming it; torch recognises its capture (and
routes the capture's memory to the graph's private pool) by a capture id that such a resumption
changes. Replaying a step is then 1 + 2 × (simulator calls) launches, all on one stream.

What a step function must obey, since a replay runs the recorded kernels on the recorded memory
and none of its Python:
- State carried from one step to the next lives in tensors that are written in place
  (`x.copy_(...)`, `x += ...`), never rebound (`self.x = ...`), and are not reallocated later.
- No host syncs (`.item()`, `bool(t)`, `.cpu()`, `nonzero()`, boolean-mask indexing), no tensor made
  from host data (`torch.tensor(...)`), and no shape that depends on data.
- Python values (ints, flags) are frozen at their value during capture.
The tensors it returns are the graphs' own and are overwritten by the next replay.
"""

from __future__ import annotations

import contextlib
import contextvars
import gc
from collections.abc import Callable, Sequence
from typing import Generic, TypeVar, cast

import torch
import warp as wp

from locomotion.errors import UserInputError, first_line

Out = TypeVar("Out")
T = TypeVar("T")

_recording: contextvars.ContextVar[CapturedStep | None] = contextvars.ContextVar("recording", default=None)


_warp_streams: dict[tuple[torch.device, int], wp.Stream] = {}


def recording() -> CapturedStep | None:
    """The CapturedStep recording right now, if any (the simulator hands it its Warp launches)."""
    return _recording.get()


def warp_stream(stream: torch.cuda.Stream) -> wp.Stream:
    """Torch's `stream` as a Warp stream, one wrapper per stream for the whole process: freeing any
    wrapper makes Warp forget its stream, and torch's pool hands the same streams out again."""
    key = (stream.device, stream.cuda_stream)  # by device too: every default stream's handle is 0
    if key not in _warp_streams:
        wp.init()  # a step with no simulator in it may come first
        _warp_streams[key] = wp.stream_from_torch(stream)
    return _warp_streams[key]


class CapturedStep(Generic[Out]):
    """Calls `fn()` eagerly `warmup` times, then records its next call and replays the recording on
    every call after (the recording call replays it once, so every call is one step).

    `generators` are the torch generators `fn` draws from besides the default one; the replay
    advances them as eager calls would. With `enabled=False`, or on the CPU, every call is eager.
    `remedy` ends the error a step that cannot be captured raises: the setting that makes it eager.
    """

    def __init__(
        self,
        fn: Callable[[], Out],
        device: str,
        generators: Sequence[torch.Generator] = (),
        warmup: int = 2,
        enabled: bool = True,
        remedy: str = "run it with --eager",
    ):
        self._fn = fn
        self._device = device
        self._generators = generators
        self._warmup = warmup
        self._remedy = remedy
        self.enabled = enabled and device.startswith("cuda")
        self._calls = 0
        self._launches: list[Callable[[], None]] | None = None  # the replay, in order
        self._out: Out | None = None
        if self.enabled:
            self._stream = torch.cuda.Stream(device)
            self._warp_stream = warp_stream(self._stream)

    @property
    def captured(self) -> bool:
        return self._launches is not None

    def __call__(self) -> Out:
        if self._launches is None:
            if not self.enabled:
                return self._fn()
            if self._calls < self._warmup:
                self._calls += 1
                return self._on_side_stream(self._fn)
            self._on_side_stream(self._record)
        assert self._launches is not None
        for launch in self._launches:
            launch()
        return cast(Out, self._out)  # what `fn` returned while recorded, None included

    def between_graphs(self, launch: Callable[[], None]) -> None:
        """Called while recording, where the step launches a graph of its own (the simulator's):
        close the torch graph so far, replay `launch` there, and open the next torch graph."""
        self._end_torch_graph()
        assert self._launches is not None
        self._launches.append(launch)
        self._begin_torch_graph()

    def _on_side_stream(self, fn: Callable[[], T]) -> T:
        """Run `fn` on the capture stream, ordered after and before torch's current stream, so
        that lazily made handles and workspaces belong to the stream the graphs are captured on."""
        current = torch.cuda.current_stream(self._device)
        self._stream.wait_stream(current)
        with torch.cuda.stream(self._stream):
            out = fn()
        current.wait_stream(self._stream)
        return out

    def _record(self) -> None:
        self._launches = []
        self._pool = torch.cuda.graph_pool_handle()  # shared: the graphs replay in recorded order
        torch.cuda.synchronize(self._device)
        # no garbage collection inside the capture: freeing a graph or memory there breaks it
        gc.collect()
        gc_was_enabled = gc.isenabled()
        token = _recording.set(self)
        # a capture that fails cannot end cleanly, and leaves the generators it drew from "capturing"
        # (every eager draw after then raises): they get back their state from before it (graphs
        # recorded earlier keep the old one, but the failure ends the run)
        index = torch.device(self._device).index
        default = torch.cuda.default_generators[torch.cuda.current_device() if index is None else index]
        generators = [default, *self._generators]
        states = [generator.clone_state() for generator in generators]
        try:
            gc.disable()
            self._begin_torch_graph()
            self._out = self._fn()
            self._end_torch_graph()
        except BaseException as e:
            self._abandon_torch_graph()
            for generator, state in zip(generators, states, strict=True):
                generator.graphsafe_set_state(state)
            self._launches = None
            if not isinstance(e, RuntimeError):
                raise
            raise UserInputError(
                f"This step cannot be captured as a CUDA graph ({first_line(e)}); {self._remedy}"
            ) from e
        finally:
            _recording.reset(token)
            if gc_was_enabled:
                gc.enable()
        wp.synchronize_device(self._device)  # Warp releases what it queued during the recording

    def _begin_torch_graph(self) -> None:
        self._graph = torch.cuda.CUDAGraph()
        for generator in self._generators:
            # torch >= 2.12 registers the generators it meets by itself and drops this method
            register = getattr(self._graph, "register_generator_state", None)
            if register is not None:
                register(generator)
        self._graph.capture_begin(pool=self._pool, capture_error_mode="thread_local")
        # Warp frees memory and destroys graphs at once (calls a capture forbids) unless it knows
        # of an open capture; told of this one, it queues them until its next device synchronize
        wp.capture_begin(stream=self._warp_stream, external=True, capture_mode=wp.CaptureMode.THREAD_LOCAL)

    def _end_torch_graph(self) -> None:
        wp.capture_end(stream=self._warp_stream)
        self._graph.capture_end()
        assert self._launches is not None
        self._launches.append(self._graph.replay)

    def _abandon_torch_graph(self) -> None:
        """End the captures that a failed recording left open (if any), so the stream works again."""
        with contextlib.suppress(RuntimeError):
            wp.capture_end(stream=self._warp_stream)
        with contextlib.suppress(RuntimeError):
            self._graph.capture_end()
