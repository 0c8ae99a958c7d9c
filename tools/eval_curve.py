"""Evaluate every checkpoint of a run, to find when a policy first meets a bar.

    python tools/eval_curve.py RUN_DIR [--every K] [--bar-lin 0.15 --bar-yaw 0.2 --bar-falls 0.02]

Prints one row per evaluated checkpoint: iteration, training minutes at that iteration (from
metrics.csv), the `locomotion eval` metrics, and whether the bar is met; writes `eval_curve.csv` in
RUN_DIR. With K > 1, the checkpoints skipped just before the first one meeting the bar are evaluated
too, so that the first meeting it is found exactly.
"""

from __future__ import annotations

import argparse

from locomotion.time_to_bar import (
    add_bar_options,
    bar_from,
    eval_curve,
    first_met,
    holds_after_first,
    run_dir_arg,
)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("run_dir", type=run_dir_arg)
    parser.add_argument(
        "--every", type=int, default=1, help="evaluate every K-th checkpoint (and the last), then refine"
    )
    parser.add_argument("--device", default=None)
    add_bar_options(parser)
    args = parser.parse_args()
    rows = eval_curve(args.run_dir, bar_from(args), args.every, args.device)
    first = first_met(rows)
    if first is None:
        print("bar not met")
    else:
        held = "held by every later evaluated checkpoint" if holds_after_first(rows) else "lost again later"
        print(f"first checkpoint meeting the bar: {first['iteration']} at {first['minutes']} min; {held}")


if __name__ == "__main__":
    main()
