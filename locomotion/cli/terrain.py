"""`locomotion terrain`: a PNG overview of a task's terrain grid."""

from __future__ import annotations

import argparse
from pathlib import Path

from locomotion.cli.common import add_overrides, check_output_file, formatter
from locomotion.errors import UserInputError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "terrain", help="draw a task's terrain grid to a PNG", formatter_class=formatter()
    )
    p.add_argument("task", help="bundled task name or task .toml path")
    p.add_argument("--png", type=Path, required=True, metavar="FILE", help="where to write the image")
    add_overrides(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from locomotion.config import load_task
    from locomotion.terrain.grid import generate
    from locomotion.terrain.preview import save_preview

    task = load_task(args.task, tuple(args.overrides))
    if task.terrain.kind != "grid":
        raise UserInputError(f"Task {task.name!r} is on flat ground (terrain.kind = {task.terrain.kind!r})")
    check_output_file(args.png, ".png")
    terrain = generate(task.terrain)
    save_preview(terrain, args.png, f"{task.name}: {terrain.num_levels} levels x {terrain.num_cols} columns")
    print(f"wrote {args.png}")
