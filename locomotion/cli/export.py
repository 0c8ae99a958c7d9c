"""`locomotion export`: ONNX and TorchScript policies from a checkpoint."""

from __future__ import annotations

import argparse
from pathlib import Path

from locomotion.cli.common import check_output_dir, formatter
from locomotion.export import export


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "export", help="write policy.onnx and policy.pt from a checkpoint", formatter_class=formatter()
    )
    p.add_argument("checkpoint", type=Path, help="model_<i>.pt")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: beside the checkpoint)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    if args.out is not None:
        check_output_dir(args.out)
    onnx_path, jit_path = export(args.checkpoint, args.out)
    print(f"wrote {onnx_path}")
    print(f"wrote {jit_path}")
