"""One logged scalar of a run over training time, as a table (e.g. the terrain level of a rough run).

    python tools/metric_series.py RUN_DIR Curriculum/mean_level [--every-s 60] [--at-least 6]

Prints the value at the first iteration past each `--every-s` seconds of training, and the last;
with `--at-least X`, also when the value first reached X.
"""

from __future__ import annotations

import argparse

from locomotion.time_to_bar import run_dir_arg
from locomotion.train.logger import read_metrics


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("run_dir", type=run_dir_arg)
    parser.add_argument("tag")
    parser.add_argument("--every-s", type=float, default=60.0, help="seconds of training between rows")
    parser.add_argument("--at-least", type=float, help="report when the value first reached this")
    args = parser.parse_args()

    series = read_metrics(args.run_dir).get(args.tag)
    if not series:
        raise SystemExit(f"{args.run_dir} logged no {args.tag!r}")
    print(f"| minutes | iteration | {args.tag} |\n| ---: | ---: | ---: |")
    next_mark = 0.0
    for i, (iteration, seconds, value) in enumerate(series):
        if seconds >= next_mark or i == len(series) - 1:
            print(f"| {seconds / 60:.2f} | {iteration} | {value:.3f} |")
            next_mark = (seconds // args.every_s + 1) * args.every_s
    top_iteration, top_seconds, top = max(series, key=lambda point: point[2])
    print(f"max {top:.3f} at {top_seconds / 60:.2f} min (iteration {top_iteration})")
    if args.at_least is not None:
        reached = next(((it, s) for it, s, v in series if v >= args.at_least), None)
        print(
            f"first reached {args.at_least} at {reached[1] / 60:.2f} min (iteration {reached[0]})"
            if reached
            else f"never reached {args.at_least}"
        )


if __name__ == "__main__":
    main()
