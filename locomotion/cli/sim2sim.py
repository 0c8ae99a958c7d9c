"""`locomotion sim2sim`: an export folder in plain MuJoCo on the CPU (`locomotion/deploy.py`)."""

from __future__ import annotations

import argparse

from locomotion.cli.common import formatter
from locomotion.errors import UserInputError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "sim2sim",
        help="run an exported policy in plain MuJoCo and print its tracking",
        formatter_class=formatter(),
        description="Builds the model from policy.json's MJCF, runs policy.onnx with onnxruntime and "
        "steps mujoco.mj_step with the exported PD gains and timing. Without --command, one robot per "
        "eval command, as `locomotion eval` measures; with it, one robot through the segments in order. "
        "locomotion/deploy.py does the same alone: copy it and run `python deploy.py EXPORT_DIR ...`.",
        arguments=_arguments,
    )
    p.set_defaults(func=run)


def _arguments(parser: argparse.ArgumentParser) -> None:
    from locomotion import deploy  # mujoco and numpy: imported once this is the command given

    deploy.add_arguments(parser)


def run(args: argparse.Namespace) -> None:
    from locomotion import deploy

    try:
        print(deploy.run(args))
    except deploy.DeployError as e:
        raise UserInputError(str(e)) from None
