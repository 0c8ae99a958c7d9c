"""Ctrl-C and SIGTERM during training: finish the iteration, checkpoint it, stop.

The signal handler only records the signal. The training loops read `requested` between iterations,
on the host, and stop there (`Interrupted`); a handler never touches tensors, since on CUDA a policy
step may be a graph replay in flight. A second signal stops at once (`KeyboardInterrupt`).
"""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(Exception):
    """Training stopped after iteration `iteration` on a signal; `checkpoint` holds that iteration once
    the runner has saved it (on the main rank)."""

    def __init__(self, iteration: int, signum: int):
        super().__init__(f"stopped by {signal.Signals(signum).name} after iteration {iteration}")
        self.iteration = iteration
        self.signum = signum
        self.checkpoint: Path | None = None

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signum).name


class Interrupt:
    """While entered (in the main thread, once: one per training run), the first SIGINT or SIGTERM
    sets `signum`; the next one raises `KeyboardInterrupt`. A signal the process ignores stays
    ignored. On exit the previous handlers come back."""

    DEFAULT = signal.SIGINT  # what a rank that got no signal reports when another rank did

    def __init__(self) -> None:
        self.signum: int | None = None
        self._previous: dict[int, Any] = {}

    @property
    def requested(self) -> bool:
        return self.signum is not None

    def __enter__(self) -> Interrupt:
        if threading.current_thread() is threading.main_thread():  # signals reach the main thread only
            for signum in SIGNALS:
                if signal.getsignal(signum) is not signal.SIG_IGN:  # as a background job ignores Ctrl-C
                    self._previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(
        self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None
    ) -> None:
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signum is not None:
            raise KeyboardInterrupt
        self.signum = signum
        # os.write, not print: the main thread may be inside a print to the same stream
        name = signal.Signals(signum).name
        os.write(
            2, f"\n{name}: stopping after this iteration, with a checkpoint (again: stop now)\n".encode()
        )
