"""Choosing the compute device. Asking for CUDA where there is none is an error, never a fallback."""

from __future__ import annotations

import torch
import warp as wp

from locomotion.errors import DeviceError, UserInputError


def resolve_device(requested: str | None = None) -> str:
    """`cuda` (or `cuda:N`) or `cpu`. None picks CUDA when present. Names match in torch and Warp."""
    wp.config.log_level = wp.LOG_WARNING  # no banner or per-module compile lines
    wp.init()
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
