"""Issue 14's speed figures in one sitting: this checkout beside a baseline checkout, on one machine.

    git worktree add .baseline 6584057
    python tools/bench_sitting.py --baseline .baseline --out sitting.jsonl
    python tools/bench_sitting.py --out sitting.jsonl --table     # the table of what has run

Every training run is `tools/bench_train.py` (env steps/s, collection and update seconds, seconds to
iteration 0); for each task and env count the two checkouts run back to back, and the first one
twice in the order baseline, HEAD, HEAD, baseline, so that a machine growing slower or faster over the
sitting shows up rather than biasing the ratio. `locomotion bench` then gives the physics-only rate
that collection is compared with. Each finished run is appended to --out as one JSON line at once
and is not run again when the command is repeated with the same --out, so a sitting cut short (a
device call's time limit) goes on where it stopped; a repeat on another card or host, or with other
--iterations or --skip, is refused. A failed run is recorded with its error, the sitting goes on,
and a repeat tries it again.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import platform
import re
import statistics
import subprocess
import sys
from pathlib import Path

TOOLS = Path(__file__).resolve().parent
sys.path.insert(0, str(TOOLS))

from bench_train import ROOT, bench  # noqa: E402

from locomotion.cli.common import positive  # noqa: E402

# go1-rough at HEAD on the baseline's 0.1 m heightfield, whose gaps cannot be 0.1 m wide
ROUGH_AT_BASELINE_RESOLUTION = (
    "terrain.resolution=0.1",
    "terrain.level_ranges={stepping_stones = {gap = [0.2, 0.5]}}",
)


@dataclasses.dataclass(frozen=True)
class Run:
    checkout: str  # "baseline" or "head"
    task: str
    num_envs: int
    repeat: int = 0  # the second run of the same thing is 1
    overrides: tuple[str, ...] = ()

    @property
    def key(self) -> str:
        return f"{self.checkout} {self.task} {self.num_envs} {self.repeat} {' '.join(self.overrides)}"


@dataclasses.dataclass(frozen=True)
class PhysicsRun:
    robot: str
    num_envs: int

    @property
    def key(self) -> str:
        return f"bench {self.robot} {self.num_envs}"


def plan() -> list[Run | PhysicsRun]:
    """The sitting, in order: go1-flat at 4096 envs twice each, g1-flat and go1-rough, the scaling
    table, then physics alone for both robots."""
    runs: list[Run | PhysicsRun] = [
        Run("baseline", "go1-flat", 4096),
        Run("head", "go1-flat", 4096),
        Run("head", "go1-flat", 4096, repeat=1),
        Run("baseline", "go1-flat", 4096, repeat=1),
    ]
    for task, head_overrides in (("g1-flat", ()), ("go1-rough", ROUGH_AT_BASELINE_RESOLUTION)):
        runs += [Run("baseline", task, 4096), Run("head", task, 4096, overrides=head_overrides)]
    for num_envs in (1024, 16384, 32768):
        runs += [Run("baseline", "go1-flat", num_envs), Run("head", "go1-flat", num_envs)]
    return [*runs, PhysicsRun("go1", 4096), PhysicsRun("g1", 4096)]


def machine() -> dict:
    """The card and the host, for BENCHMARKS' record of each figure; read without CUDA, so that this
    process holds no context on the card while the runs are timed."""
    try:
        smi = ["nvidia-smi", "--query-gpu=name", "--format=csv,noheader"]
        card = subprocess.run(smi, capture_output=True, text=True, check=True).stdout.splitlines()[0]
    except (OSError, subprocess.CalledProcessError, IndexError):
        card = "no CUDA device"
    cpuinfo = Path("/proc/cpuinfo")
    cpu = re.search(r"model name\s*:\s*(.*)", cpuinfo.read_text()) if cpuinfo.exists() else None
    return {"card": card, "host": platform.node(), "host_cpu": cpu.group(1) if cpu else "unknown"}


def physics_rate(run: PhysicsRun) -> dict:
    """`locomotion bench`'s env steps/s with random actions, at this checkout."""
    command = [sys.executable, "-m", "locomotion", "bench", "--robot", run.robot]
    command += ["--num-envs", str(run.num_envs)]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, check=True)
    rate = re.search(r"env steps/s\s+([\d,]+)", result.stdout)
    if rate is None:
        raise RuntimeError(f"no env steps/s in locomotion bench's output: {result.stdout[-500:]}")
    return {"robot": run.robot, "num_envs": run.num_envs, "env_steps_per_s": int(rate[1].replace(",", ""))}


def execute(run: Run | PhysicsRun, baseline: Path, iterations: int, skip: int) -> dict:
    if isinstance(run, PhysicsRun):
        return physics_rate(run)
    args = argparse.Namespace(
        task=run.task, num_envs=run.num_envs, iterations=iterations, skip=skip, eager=False,
        repo=baseline if run.checkout == "baseline" else ROOT, overrides=list(run.overrides),
    )  # fmt: skip
    return bench(args)


def read_rows(out: Path) -> list[dict]:
    return [json.loads(line) for line in out.read_text().splitlines() if line.strip()] if out.exists() else []


def sitting(args: argparse.Namespace) -> None:
    """Run what `plan()` holds and --out does not (a failed run again), on the machine and with the
    settings of the rows already there."""
    rows = read_rows(args.out)
    here = machine() | {"iterations": args.iterations, "skip": args.skip}
    for name, value in here.items():
        other = next((row.get(name) for row in rows if row.get(name) != value), value)
        if other != value:
            sys.exit(
                f"{args.out} holds runs with {name} {other!r}, not {value!r}: a ratio is of one machine "
                "and one setting; give another --out"
            )
    done = {row["key"] for row in rows if "error" not in row}
    for run in plan():
        if run.key in done:
            continue
        print(f"running {run.key}", flush=True)
        try:
            result = execute(run, args.baseline, args.iterations, args.skip)
        except (Exception, SystemExit) as error:  # bench_train exits on a failed run
            result = {"error": str(getattr(error, "stderr", None) or error)[-2000:]}
        utc = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M")
        row = {"key": run.key, **dataclasses.asdict(run), **here, "utc": utc, **result}
        with args.out.open("a") as out:
            out.write(json.dumps(row) + "\n")


def table(rows: list[dict]) -> str:
    """Markdown: per task and env count, each checkout's runs and HEAD's mean over the baseline's mean."""
    lines = [
        "| task | envs | baseline env steps/s | HEAD env steps/s | HEAD / baseline | HEAD collection-only"
        " | s to iteration 0, baseline / HEAD |",
        "| --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    trained = [row for row in rows if "task" in row and "error" not in row]
    for task, num_envs in dict.fromkeys((row["task"], row["num_envs"]) for row in trained):
        same = [row for row in trained if (row["task"], row["num_envs"]) == (task, num_envs)]
        by = {c: [row for row in same if row["checkout"] == c] for c in ("baseline", "head")}
        rates = {c: [row["env_steps_per_s"] for row in by[c]] for c in by}
        ratio = (
            f"{statistics.mean(rates['head']) / statistics.mean(rates['baseline']):.2f}×"
            if rates["head"] and rates["baseline"]
            else "-"
        )

        def cells(values: list) -> str:
            return ", ".join(f"{v:,}" if isinstance(v, int) else str(v) for v in values) or "-"

        collection = [row["collection_steps_per_s"] for row in by["head"]]
        start = {c: [row["seconds_to_iteration_0"] for row in by[c]] for c in by}
        lines.append(
            f"| {task} | {num_envs} | {cells(rates['baseline'])} | {cells(rates['head'])} | {ratio} | "
            f"{cells(collection)} | {cells(start['baseline'])} / {cells(start['head'])} |"
        )
    for row in rows:
        if "robot" in row and "error" not in row:
            lines.append(f"\n`locomotion bench --robot {row['robot']} --num-envs {row['num_envs']}`: "
                         f"{row['env_steps_per_s']:,} env steps/s")  # fmt: skip
    succeeded = {row["key"] for row in rows if "error" not in row}
    failed = dict.fromkeys(row["key"] for row in rows if "error" in row and row["key"] not in succeeded)
    return "\n".join(lines + [f"\nfailed: {key}" for key in failed])


def main() -> None:
    formatter = argparse.RawDescriptionHelpFormatter
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=formatter)
    parser.add_argument("--out", type=Path, required=True, help="JSON lines: read to resume, appended to")
    parser.add_argument("--baseline", type=Path, help="the baseline's checkout (a git worktree)")
    parser.add_argument("--table", action="store_true", help="print the table of --out and run nothing")
    parser.add_argument("--iterations", type=positive, default=25)
    parser.add_argument(
        "--skip", type=positive, default=8, help="iterations left out of the medians (warm-up)"
    )
    args = parser.parse_args()
    if args.table:
        print(table(read_rows(args.out)))
        return
    if args.baseline is None or not (args.baseline / "locomotion").is_dir():
        parser.error(f"--baseline {args.baseline} is not a checkout of locomotion")
    if args.skip >= args.iterations:
        parser.error(f"--skip {args.skip} leaves no iteration of --iterations {args.iterations}")
    args.baseline = args.baseline.resolve()
    sitting(args)
    print(table(read_rows(args.out)))


if __name__ == "__main__":
    main()
