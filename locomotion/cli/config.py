"""`locomotion config`: a task as it resolves, with every key's type, range and default."""

from __future__ import annotations

import argparse

from locomotion.cli.common import add_overrides, formatter


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "config",
        help="print a task's resolved config as TOML, with each key's type, range and default",
        formatter_class=formatter(),
        description="Every key that `--set` accepts, as the task resolves (with the --set given here): "
        "`key = value  # type, range; default`. A term table lists its term's other parameters as "
        "comments. The output is a task file of its own.",
    )
    p.add_argument("task", help="bundled task name or task .toml path")
    add_overrides(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from locomotion.config import load_task
    from locomotion.config_toml import annotated_toml

    print(annotated_toml(load_task(args.task, tuple(args.overrides))), end="")
