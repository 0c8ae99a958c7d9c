"""`locomotion export`: a checkpoint's policy as a deployable folder: policy.onnx, .json and .pt2."""

from __future__ import annotations

import argparse
from pathlib import Path

from locomotion.cli.common import check_output_dir, formatter


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "export",
        help="write policy.onnx, policy.json and policy.pt2 from a checkpoint",
        formatter_class=formatter(),
        description="policy.json describes everything a runtime needs besides the network: robot and "
        "MJCF, PD gains, timing, observation terms, commands. `locomotion sim2sim` runs the folder.",
    )
    p.add_argument(
        "checkpoint",
        type=Path,
        metavar="CHECKPOINT_OR_RUN",
        help="model_<i>.pt, or a run directory (its newest)",
    )
    p.add_argument("--out", type=Path, default=None, help="output folder (default: beside the checkpoint)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from locomotion.cli.runs import export_checkpoint
    from locomotion.train.checkpoint import load_checkpoint

    checkpoint = export_checkpoint(args.checkpoint)
    check_output_dir(args.out if args.out is not None else checkpoint.parent)
    load_checkpoint(checkpoint)  # a bad file fails here, export() reads it again
    from locomotion.export import export  # heavy: once the input is checked (locomotion/cli/__init__.py)

    for path in export(checkpoint, args.out):
        print(f"wrote {path}")
