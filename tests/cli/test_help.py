"""`locomotion --help`, `list` and every `SUBCOMMAND --help` import none of the heavy libraries, so
they answer at once (docs/BENCHMARKS.md has the timings; this checks the imports, not the clock)."""

from __future__ import annotations

import re

import pytest

from locomotion.cli import COMMANDS, build_parser
from tests.conftest import run_cli

HEAVY = {"torch", "warp", "mujoco_warp", "rsl_rl", "viser", "mujoco", "onnxruntime", "wandb", "imageio"}
SUBCOMMANDS = sorted(build_parser()._subparsers._group_actions[0].choices)  # type: ignore[union-attr]
# sim2sim's options are deploy.py's, a file that runs alone with mujoco and numpy.
ALLOWED = {"sim2sim": {"mujoco"}}


def imported(stderr: str) -> set[str]:
    """The top-level packages that `python -X importtime` reports as imported."""
    return {m.group(1).split(".")[0] for m in re.finditer(r"\|\s+([\w.]+)\s*$", stderr, re.MULTILINE)}


@pytest.mark.parametrize("words", [["--help"], ["list"], *([name, "--help"] for name in SUBCOMMANDS)])
def test_help_and_list_import_nothing_heavy(words):
    result = run_cli(*words, env={"PYTHONPROFILEIMPORTTIME": "1"}, timeout=60)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stdout.strip()
    heavy = imported(result.stderr) & HEAVY - ALLOWED.get(words[0], set())
    assert not heavy, f"`locomotion {' '.join(words)}` imports {sorted(heavy)}"


def test_every_command_is_listed_and_train_help_points_to_config():
    assert len(SUBCOMMANDS) == len(COMMANDS)
    result = run_cli("train", "--help")
    assert "`locomotion config TASK`" in " ".join(result.stdout.split())  # as wrapped for the terminal
