"""Options and argument types shared by the commands (env, device, overrides, the viewers' server).

Every `locomotion/cli/` module imports only the standard library and light modules of ours at its
top, so that `locomotion --help` and each `SUBCOMMAND --help` answer at once: torch, Warp, MuJoCo,
rsl_rl and viser are imported inside the commands' `run`."""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

from locomotion.errors import UserInputError, note

CPU_NUM_ENVS = 64
GPU_NUM_ENVS = 4096
TARGET_HELP = "bundled task name, task .toml path, run directory, or a checkpoint (model_<i>.pt) in one"
DEFAULT_HOST = "127.0.0.1"  # this machine only, unless --host says otherwise
DEFAULT_PORT = 8080


class _DefaultsFormatter(argparse.HelpFormatter):
    """Appends `(default: X)` to an option's help, unless the help already says its default or
    there is none to show."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        nothing = action.default is None or action.default is False or action.default == []
        if "default" in text or nothing or action.default == argparse.SUPPRESS:
            return text
        return f"{text} (default: {action.default})"


def formatter() -> type[argparse.HelpFormatter]:
    return _DefaultsFormatter


def add_env_options(parser: argparse.ArgumentParser, num_envs_help: str) -> None:
    parser.add_argument("--device", default=None, help="cuda, cuda:N or cpu (default: cuda when present)")
    parser.add_argument("--num-envs", type=positive, default=None, help=num_envs_help)


def add_eager_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--eager",
        action="store_true",
        help="launch each policy step's kernels (in training, PPO's update steps' too) one by one instead "
        "of replaying them as CUDA graphs (slower; the reference the graphs are tested against, and a "
        "way to debug a new term)",
    )


def add_overrides(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a task config field, e.g. rewards.feet_air_time.weight=0.5; repeatable "
        "(`locomotion config TASK` lists every field, its type, default and range)",
    )


def add_server_options(parser: argparse.ArgumentParser) -> None:
    """--port and --host of the browser viewers (`replay` and `play --viewer`)."""
    parser.add_argument("--port", type=port, default=DEFAULT_PORT, help="port to serve the viewer on")
    parser.add_argument("--host", default=DEFAULT_HOST, help="address to serve on (0.0.0.0: every interface)")


def positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def positive_float(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def port(text: str) -> int:
    value = int(text)
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"must be in 0..65535, got {value}")
    return value


def check_output_file(path: Path, suffix: str) -> None:
    """Fail before any work, not after it, when `path` cannot be written as a `suffix` file."""
    if path.is_dir():
        raise UserInputError(f"{path} is a directory; give a file name ending in {suffix}")
    if path.suffix != suffix:
        raise UserInputError(f"{path}: the file name must end in {suffix}")
    _check_writable(path, _existing_parent(path))


def check_output_dir(path: Path) -> None:
    """Fail before any work when `path` exists and is not a directory, or cannot be made or written."""
    if path.exists() and not path.is_dir():
        raise UserInputError(f"{path} is a file, not a directory")
    _check_writable(path, path if path.is_dir() else _existing_parent(path))


def _existing_parent(path: Path) -> Path:
    """The nearest existing ancestor, which must be a directory: missing ones are made when writing."""
    ancestor = path.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise UserInputError(f"{path}: {ancestor} is a file, not a directory")
    return ancestor


def _check_writable(path: Path, folder: Path) -> None:
    """Create (and at once remove) a file in `folder`: the one test that a read-only file system,
    permissions and quotas all answer truly."""
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as e:
        raise UserInputError(f"{path} cannot be written: {folder}: {e.strerror}") from None


def chosen_device(requested: str | None) -> str:
    """--device resolved; when it was left out, one line on stderr says which device was picked."""
    from locomotion.sim.device import resolve_device  # torch and Warp: only once a command runs

    device = resolve_device(requested)
    if requested is None:
        why = "the first CUDA device" if device.startswith("cuda") else "no CUDA device was found"
        note(f"running on {device}: {why} (choose with --device cuda|cuda:N|cpu)")
    return device


def device_and_envs(
    args: argparse.Namespace, cpu: int = CPU_NUM_ENVS, gpu: int = GPU_NUM_ENVS
) -> tuple[str, int]:
    """The resolved device, and --num-envs or the default for that device."""
    device = chosen_device(args.device)
    return device, args.num_envs or (gpu if device.startswith("cuda") else cpu)
