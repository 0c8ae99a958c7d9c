"""Choosing the compute device, and a clock that waits for it. Asking for CUDA where there is none is an
error, never a fallback."""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time
from collections.abc import Iterator

import torch
import warp as wp

from locomotion.errors import DeviceError, UserInputError

# Warp's native init prints this on stderr wherever no CUDA driver is installed (warp/native/
# cuda_util.cpp, with no setting to turn it off): on a CPU-only machine it is expected, not news.
NO_DRIVER_LINE = "Warp CUDA warning: Could not find or load the NVIDIA CUDA driver."


def init_warp() -> None:
    """`wp.init()` without its banner and per-module compile lines, and without the no-driver line
    on a machine without CUDA; anything else it prints still shows."""
    wp.config.log_level = wp.LOG_WARNING
    with _stderr_without(NO_DRIVER_LINE):
        wp.init()


@contextlib.contextmanager
def _stderr_without(prefix: str) -> Iterator[None]:
    """Hold back what is written to file descriptor 2 (C code writes there directly) and pass it
    on afterwards, less the lines that start with `prefix`."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as held:
        os.dup2(held.fileno(), 2)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            held.seek(0)
            lines = held.read().decode(errors="replace").splitlines(keepends=True)
            sys.stderr.write("".join(line for line in lines if not line.startswith(prefix)))
            sys.stderr.flush()


def resolve_device(requested: str | None = None) -> str:
    """`cuda` (or `cuda:N`) or `cpu`. None picks CUDA when present. Names match in torch and Warp."""
    init_warp()
    cuda_present = wp.is_cuda_available() and torch.cuda.is_available()
    if requested is None:
        return "cuda:0" if cuda_present else "cpu"
    if requested == "cpu":
        return "cpu"
    name = "cuda:0" if requested == "cuda" else requested
    index = name.removeprefix("cuda:")
    if not (name.startswith("cuda:") and index.isdigit()):
        raise UserInputError(f"Unknown device {requested!r}. Valid devices are: ['cuda', 'cuda:N', 'cpu']")
    if not cuda_present:
        raise DeviceError(f"--device {requested} was asked for, but no CUDA device is available")
    count = torch.cuda.device_count()
    if int(index) >= count:
        raise DeviceError(f"--device {requested} was asked for, but there are only {count} CUDA devices")
    return f"cuda:{int(index)}"


def device_clock(device: str) -> float:
    """The monotonic clock, read once the device has finished its queued work (one sync)."""
    if device.startswith("cuda"):
        torch.cuda.synchronize(device)
    return time.monotonic()
