"""`locomotion eval`: the fixed-seed evaluation, over the task's commands or its terrain matrix."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from locomotion.cli.common import (
    TARGET_HELP,
    add_eager_option,
    add_env_options,
    add_overrides,
    check_output_dir,
    check_output_file,
    chosen_device,
    formatter,
)
from locomotion.config import check_terrain_grid, eval_num_envs
from locomotion.errors import UserInputError


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "eval",
        help="evaluate a policy on fixed commands, or on every terrain type and level",
        formatter_class=formatter(),
        description="Each env follows one of the task's [eval] commands (round robin) for duration_s, "
        "without randomization: lin-vel and yaw-rate errors, fall rate and episode length. With "
        "--terrain-matrix, robots walk eval.terrain_command on every tile type x level instead: "
        "success rate, distance and tracking error per cell, as CSV, JSON and a heatmap. With "
        "--terrain, they walk it on held-out terrains: one tile each, parameters of your choosing.",
    )
    p.add_argument("task", metavar="TASK_OR_RUN", help=TARGET_HELP)
    p.add_argument(
        "--checkpoint",
        type=Path,
        help="model_<i>.pt (default: a run's newest checkpoint, or the task's bundled policy)",
    )
    add_env_options(
        p,
        "envs (default: commands x eval.envs_per_command; with --terrain-matrix: per cell, with "
        "--terrain: per terrain)",
    )
    p.add_argument(
        "--json",
        type=Path,
        default=None,
        help="the report, without --terrain-matrix (default: eval-<task>.json, or with --terrain "
        "eval-<task>-held-out.json)",
    )
    terrain = p.add_mutually_exclusive_group()
    terrain.add_argument(
        "--terrain-matrix", action="store_true", help="evaluate every terrain type x difficulty"
    )
    terrain.add_argument(
        "--terrain",
        action="append",
        default=[],
        metavar="TYPE:PARAM=VALUE,...",
        help="walk the terrain matrix's command on one tile of TYPE with these parameters, e.g. "
        "stairs_up:step_height=0.18 (the others: the level table's easiest); repeatable",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="the --terrain-matrix folder, only with it (default: eval-<task>-terrain)",
    )
    add_eager_option(p)
    add_overrides(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> None:
    from locomotion.cli.runs import task_and_checkpoint
    from locomotion.terrain.held_out import held_out_terrain

    if args.out is not None and not args.terrain_matrix:
        raise UserInputError(
            f"--out {args.out} names the --terrain-matrix folder; this report goes to --json FILE"
        )
    if args.json is not None and args.terrain_matrix:
        raise UserInputError(
            f"--json {args.json}: --terrain-matrix writes its CSV, JSON and heatmap to --out FOLDER"
        )
    task, checkpoint = task_and_checkpoint(args.task, args.checkpoint, tuple(args.overrides))
    terrains = {spec: held_out_terrain(task.terrain, spec) for spec in args.terrain}
    if args.terrain_matrix:
        check_terrain_grid(task)
        out = args.out or Path(f"eval-{task.name}-terrain")
        check_output_dir(out)
    else:
        if not terrains:  # a held-out terrain takes --num-envs robots each
            eval_num_envs(task, args.num_envs)  # raises now if too few, not after the imports
        out = args.json or Path(f"eval-{task.name}{'-held-out' if terrains else ''}.json")
        check_output_file(out, ".json")
    device = chosen_device(args.device)
    # heavy: once the input is checked (locomotion/cli/__init__.py)
    from locomotion.evaluate import (
        eval_env,
        evaluate,
        format_held_out,
        format_report,
        held_out,
        json_text,
        save_terrain_matrix,
        terrain_matrix,
    )

    if args.terrain_matrix:
        rows = terrain_matrix(task, checkpoint, args.num_envs, device, graph=not args.eager)
        for path in save_terrain_matrix(rows, out, f"{task.name}: success"):
            print(f"wrote {path}")
        success = sum(r["success_rate"] for r in rows) / len(rows)
        print(f"terrain matrix {task.name}: mean success {success:.2f} over {len(rows)} cells")
        return
    if terrains:
        rows = held_out(task, checkpoint, terrains, args.num_envs, device, graph=not args.eager)
        print(format_held_out(task, checkpoint, rows))
        text = json_text(rows)
    else:
        report = evaluate(eval_env(task, args.num_envs, device), checkpoint, graph=not args.eager)
        print(format_report(report))
        text = json_text(dataclasses.asdict(report))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"wrote {out}")
