"""`locomotion export`: ONNX and TorchScript policies from a checkpoint."""

from __future__ import annotations

import argparse
from pathlib import Path

from locomotion.cli.common import check_output_dir, formatter
from locomotion.errors import UserInputError
from locomotion.export import EXPORTED, export


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "export", help="write policy.onnx and policy.pt from a checkpoint", formatter_class=formatter()
    )
    p.add_argument("checkpoint", type=Path, help="model_<i>.pt")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: beside the checkpoint)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    out = args.out or args.checkpoint.parent
    check_output_dir(out)
    for name in EXPORTED:
        if (out / name).resolve() == args.checkpoint.resolve():
            raise UserInputError(
                f"export would overwrite its checkpoint {args.checkpoint}; give another --out"
            )
    onnx_path, jit_path = export(args.checkpoint, out)
    print(f"wrote {onnx_path}")
    print(f"wrote {jit_path}")
