"""`locomotion list`: the bundled tasks and robots."""

from __future__ import annotations

import argparse


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("list", help="list the bundled tasks and robots")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from locomotion.config import bundled_tasks, load_task
    from locomotion.robot import bundled_robots, load_robot

    print("tasks:")
    for name in bundled_tasks():
        task = load_task(name)
        print(f"  {name:12} robot {task.robot:6} {task.description}")
    print("robots:")
    for name in bundled_robots():
        robot = load_robot(name)
        print(f"  {name:12} {len(robot.joints)} actuated joints, {len(robot.feet)} feet  ({robot.mjcf.name})")
