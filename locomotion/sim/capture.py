"""One CUDA graph for a whole step of torch and Warp work, replayed instead of launched from Python.

Our torch side is launch-bound: a policy step is hundreds of small kernels, each costing host time
to launch. `CapturedStep` records the step once as a CUDA graph and then replays it with one launch.
Warp and torch share the capture stream, and Warp is told that the capture is external (torch's),
so that mujoco_warp's solver loop becomes a conditional node of the same graph.

What a step function must obey, since a replay runs the recorded kernels on the recorded memory
and none of its Python:
- State carried from one step to the next lives in tensors that are written in place
  (`x.copy_(...)`, `x += ...`), never rebound (`self.x = ...`), and are not reallocated later.
- No host syncs (`.item()`, `bool(t)`, `.cpu()`, `nonzero()`, boolean-mask indexing) and no
  shape that depends on data.
- Python values (ints, flags) are frozen at their value during capture.
The tensors it returns are the graph's own and are overwritten by the next replay.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Generic, TypeVar, cast

import torch
import warp as wp

from locomotion.errors import UserInputError

Out = TypeVar("Out")
T = TypeVar("T")


def capturing() -> bool:
    """True while a CUDA graph capture is recording on torch's current stream."""
    return torch.cuda.is_available() and torch.cuda.is_current_stream_capturing()


class CapturedStep(Generic[Out]):
    """Calls `fn()` eagerly `warmup` times, then records its next call as one CUDA graph and replays
    that graph on every call after (the recording call replays it once, so every call is one step).

    `generators` are the torch generators `fn` draws from besides the default one; the graph
    advances them as eager calls would. With `enabled=False`, or on the CPU, every call is eager.
    """

    def __init__(
        self,
        fn: Callable[[], Out],
        device: str,
        generators: Sequence[torch.Generator] = (),
        warmup: int = 2,
        enabled: bool = True,
    ):
        self._fn = fn
        self._device = device
        self._generators = generators
        self._warmup = warmup
        self.enabled = enabled and device.startswith("cuda")
        self._calls = 0
        self._graph: torch.cuda.CUDAGraph | None = None
        self._out: Out | None = None
        if self.enabled:
            self._stream = torch.cuda.Stream(device)
            self._warp_stream = wp.stream_from_torch(self._stream)

    @property
    def captured(self) -> bool:
        return self._graph is not None

    def __call__(self) -> Out:
        if self._graph is None:
            if not self.enabled:
                return self._fn()
            if self._calls < self._warmup:
                self._calls += 1
                return self._on_side_stream(self._fn)
            self._on_side_stream(self._capture)
        assert self._graph is not None
        self._graph.replay()
        return cast(Out, self._out)  # what `fn` returned while captured, None included

    def _on_side_stream(self, fn: Callable[[], T]) -> T:
        """Run `fn` on the capture stream, ordered after and before torch's current stream, so
        that lazily made handles and workspaces belong to the stream the graph is captured on."""
        current = torch.cuda.current_stream(self._device)
        self._stream.wait_stream(current)
        warp_stream = wp.ScopedStream(self._warp_stream, sync_enter=False)
        with torch.cuda.stream(self._stream), wp.ScopedDevice(self._device), warp_stream:
            out = fn()
        current.wait_stream(self._stream)
        return out

    def _capture(self) -> None:
        graph = torch.cuda.CUDAGraph()
        for generator in self._generators:
            # torch >= 2.12 registers the generators it meets by itself and drops this method
            register = getattr(graph, "register_generator_state", None)
            if register is not None:
                register(generator)
        try:
            with torch.cuda.graph(graph, stream=self._stream, capture_error_mode="thread_local"):
                wp.capture_begin(stream=self._warp_stream, external=True)
                try:
                    self._out = self._fn()
                finally:
                    wp.capture_end(stream=self._warp_stream)
        except RuntimeError as e:
            first_line = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise UserInputError(
                f"This step cannot be captured as a CUDA graph ({first_line}); run it with --eager"
            ) from e
        self._graph = graph
