"""`ablate`: train every variant × seed of one config key, evaluate each, and write a report.

    out/
      runs/<key>=<value>/seed_<s>/   a run directory each (+ eval/, done.json once finished)
      report.md, learning_curves.png, terrain_level.png, top_two_share.png, terrain_matrix.png

With a bar (`--bar`), every run's checkpoints are also evaluated for the first that meets it, and
the report gives each variant's median and worst minutes and iterations to it over the seeds.

Runs go one after another in this process. A run without done.json (one a kill interrupted) is
started again from scratch; finished ones are skipped, so re-running the same command resumes. A
finished run trained with other settings (algorithm, `--set`, budget, envs) is refused, not reused.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from locomotion.ablation import DONE, Ablation
from locomotion.bar import Bar
from locomotion.deploy import SAFETY_CONSTRAINTS
from locomotion.errors import UserInputError
from locomotion.evaluate import eval_env, evaluate, save_terrain_matrix, terrain_matrix
from locomotion.figures import save_curves, save_heatmaps
from locomotion.time_to_bar import eval_curve, over_seeds, to_bar
from locomotion.train.logger import read_metrics
from locomotion.train.request import TrainRequest
from locomotion.train.runner import train

# the curriculum's final values in the table: the mean level and the share on the top two levels
CURRICULUM_TAGS = ("Curriculum/mean_level", "Curriculum/top_two_share")


def run_ablation(ablation: Ablation) -> Path:
    """Train and evaluate what is not done yet, then write the report; returns report.md."""
    ablation.check()
    for value in ablation.values:
        for seed in range(ablation.seeds):
            run_dir = ablation.run_dir(value, seed)
            if (run_dir / DONE).exists():
                print(f"[ablate] {ablation.label(value)} seed {seed}: finished earlier, skipped")
            else:
                shutil.rmtree(run_dir, ignore_errors=True)  # `train` makes it afresh
                _train_and_evaluate(ablation, value, seed, run_dir)
            if ablation.bar is not None:
                _time_to_bar(ablation, ablation.bar, run_dir)
    return write_report(ablation)


def _time_to_bar(ablation: Ablation, bar: Bar, run_dir: Path) -> None:
    """Put the run's time to `bar` (`time_to_bar.to_bar`) in its done.json, unless it is there."""
    done = json.loads((run_dir / DONE).read_text())
    if _recorded_time_to_bar(ablation, bar, done) is not None:
        return
    print(f"[ablate] {run_dir}: evaluating its checkpoints for the bar")
    rows = eval_curve(run_dir, bar, ablation.bar_every, ablation.device)
    done["to_bar"] = _bar_searched(ablation, bar) | to_bar(rows)
    (run_dir / DONE).write_text(json.dumps(done, indent=2) + "\n")


def _bar_searched(ablation: Ablation, bar: Bar) -> dict[str, Any]:
    """What done.json records of the search its `to_bar` came from: the bar and `bar_every`."""
    return {"bar": dataclasses.asdict(bar), "every": ablation.bar_every}


def _recorded_time_to_bar(ablation: Ablation, bar: Bar, done: dict[str, Any]) -> dict[str, Any] | None:
    """A run's `to_bar` from its done.json if it was found for this bar and `bar_every`, else None."""
    recorded = done.get("to_bar", {})
    searched = _bar_searched(ablation, bar)
    return recorded if all(recorded.get(key) == value for key, value in searched.items()) else None


def _train_and_evaluate(ablation: Ablation, value: str, seed: int, run_dir: Path) -> None:
    task = ablation.task(value)
    print(f"[ablate] {ablation.label(value)} seed {seed} -> {run_dir}")
    request = TrainRequest(
        task,
        run_dir,
        ablation.num_envs,
        ablation.device,
        seed,
        ablation.iterations,
        ablation.minutes,
        algo=ablation.algo,
    )
    checkpoint = train(request)
    assert checkpoint is not None  # one process: it is rank 0
    if task.terrain.kind == "grid":
        rows = terrain_matrix(task, checkpoint, None, ablation.device)
        save_terrain_matrix(rows, run_dir / "eval", ablation.label(value))
        summary = {
            "success_rate": float(np.mean([r["success_rate"] for r in rows])),
            # over the cells where some step was measured (success_rate counts the others)
            "lin_vel_error": float(np.nanmean([r["lin_vel_error"] for r in rows])),
        }
    else:
        rows = []
        summary = evaluate(eval_env(task, None, ablation.device), checkpoint).overall
    done = {
        "checkpoint": str(checkpoint),
        "settings": ablation.settings(),
        "summary": summary,
        "matrix": rows,
    }
    (run_dir / DONE).write_text(json.dumps(done, indent=2) + "\n")


Metrics = dict[str, list[tuple[int, float, float]]]  # one run's, from read_metrics


def _curve(seeds: list[Metrics], tag: str) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Mean and std over seeds of `tag`, on the iterations every seed logged."""
    per_seed = [{it: value for it, _, value in metrics.get(tag, [])} for metrics in seeds]
    common = sorted(set.intersection(*(set(s) for s in per_seed)))
    if not common:
        return None
    values = np.array([[s[it] for it in common] for s in per_seed])
    return np.array(common), values.mean(axis=0), values.std(axis=0)


def _over_training(seeds: list[Metrics], tag: str) -> list[float]:
    """Each seed's mean of `tag` over its logged iterations (none where the run did not log it)."""
    return [float(np.mean([v for *_, v in metrics[tag]])) for metrics in seeds if tag in metrics]


def _mean_std(values: list[float]) -> str:
    """Mean ± std over the seeds where the value is defined (a mean over no samples is NaN: e.g. air
    time for a policy that never lifts a foot), saying how many those are when not all; one seed's
    value alone has no std."""
    defined = [v for v in values if math.isfinite(v)]
    if not defined:
        return "-"
    mean = f"{np.mean(defined):.3f}" + (f" ± {np.std(defined):.3f}" if len(defined) > 1 else "")
    return mean + ("" if len(defined) == len(values) else f" ({len(defined)} of {len(values)} seeds)")


def write_report(ablation: Ablation) -> Path:
    out = ablation.out
    runs = {v: [ablation.run_dir(v, s) for s in range(ablation.seeds)] for v in ablation.values}
    done = {v: [json.loads((r / DONE).read_text()) for r in rs] for v, rs in runs.items()}
    metrics = {v: [read_metrics(r) for r in rs] for v, rs in runs.items()}
    figures = []
    for tag, name, ylabel in (
        ("Train/mean_step_reward", "learning_curves.png", "mean reward per step"),
        ("Curriculum/mean_level", "terrain_level.png", "mean terrain level"),
        ("Curriculum/top_two_share", "top_two_share.png", "share of robots on the top two levels"),
    ):
        curves = {ablation.label(v): c for v, ms in metrics.items() if (c := _curve(ms, tag)) is not None}
        if curves:
            save_curves(curves, out / name, ylabel)
            figures.append((ylabel, name))
    if all(d["matrix"] for ds in done.values() for d in ds):
        mean_matrices = {ablation.label(v): _mean_matrix([d["matrix"] for d in ds]) for v, ds in done.items()}
        save_heatmaps(mean_matrices, out / "terrain_matrix.png")
        figures.append(("terrain matrix: success rate, mean over seeds", "terrain_matrix.png"))

    budget = (
        f"{ablation.minutes} min" if ablation.minutes is not None else f"{ablation.iterations} iterations"
    )
    lines = [
        f"# Ablation of `{ablation.key}` on {ablation.task_name}",
        "",
        f"Values {', '.join(f'`{v}`' for v in ablation.values)}; {ablation.seeds} seed(s) each; "
        f"{budget} of {ablation.algo.upper()} training per run with {ablation.num_envs} envs on "
        f"{ablation.device}"
        + (f", with {', '.join(f'`{o}`' for o in ablation.overrides)}" if ablation.overrides else "")
        + ".",
        "",
        "Learning speed is the mean return over all iterations (the area under the learning curve); "
        "the intervention rate is the share of joint targets the safety filter changed, over training, "
        "and beside it the share outside each constraint's interval (a target may be outside several).",
        "",
    ]
    for title, name in figures:
        lines += [f"## {title[0].upper() + title[1:]}", "", f"![{title}]({name})", ""]
    if ablation.bar is not None:
        lines += _bar_section(ablation, ablation.bar, done)
    metric_names = list(next(iter(done.values()))[0]["summary"])
    header = [
        "variant",
        "final mean return",
        "learning speed",
        "final terrain level",
        "final top-two share",
        "intervention rate",
        f"outside {' / '.join(SAFETY_CONSTRAINTS)}",
        *metric_names,
    ]
    lines += [
        "## Final table (mean ± std over seeds)",
        "",
        "| " + " | ".join(header) + " |",
        "|" + " --- |" * len(header),
    ]
    for value, ms in metrics.items():
        returns = [[v for *_, v in m["Train/mean_reward"]] for m in ms if "Train/mean_reward" in m]
        final_return = [r[-1] for r in returns]
        speed = [float(np.mean(r)) for r in returns]
        levels, top_two = ([m[tag][-1][2] for m in ms if tag in m] for tag in CURRICULUM_TAGS)
        interventions = _over_training(ms, "Safety/intervention_rate")
        outside = [_over_training(ms, f"Safety/outside_{c}") for c in SAFETY_CONSTRAINTS]
        cells = [
            f"`{ablation.label(value)}`",
            *(_mean_std(x) if x else "-" for x in (final_return, speed, levels, top_two, interventions)),
            " / ".join(f"{np.mean(x):.3f}" for x in outside) if all(outside) else "-",
        ]
        cells += [_mean_std([d["summary"][m] for d in done[value]]) for m in metric_names]
        lines.append("| " + " | ".join(cells) + " |")
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _bar_section(ablation: Ablation, bar: Bar, done: dict[str, list[dict]]) -> list[str]:
    """Per variant: the median and worst minutes and iterations to the bar over the seeds, whether
    every seed held it at every later evaluated checkpoint, and each seed's own."""
    evaluated = (
        "every one"
        if ablation.bar_every == 1
        else f"every {ablation.bar_every}-th, and those just before the first meeting it"
    )
    lines = [
        "## Time to the bar",
        "",
        f"The bar: lin-vel error ≤ {bar.lin:g} m/s, yaw-rate error ≤ {bar.yaw:g} rad/s and fall rate ≤ "
        f"{bar.falls:g} in `locomotion eval`. Of each run's checkpoints {evaluated} was evaluated. Held: "
        "every later evaluated checkpoint met it too (no: a seed lost it again, or never met it). "
        "Minutes are training time (metrics.csv's `wall_time_s`).",
        "",
        "| variant | checkpoint every | median minutes | worst minutes | median iterations "
        "| worst iterations | every seed held it | per seed: minutes (iteration), held |",
        "| --- | ---: | ---: | ---: | ---: | ---: | --- | --- |",
    ]
    for value, runs in done.items():
        found = []
        for seed, d in enumerate(runs):  # `run_ablation` timed every run to the bar before the report
            recorded = _recorded_time_to_bar(ablation, bar, d)
            if recorded is None:
                where = ablation.run_dir(value, seed)
                raise UserInputError(f"{where} holds no time to this bar: run the same ablate command again")
            found.append(recorded)
        summary = over_seeds(found)
        per_seed = ", ".join(
            "not met" if r["minutes_to_bar"] is None
            else f"{r['minutes_to_bar']} ({r['iteration_to_bar']}), {'held' if r['holds_after'] else 'lost'}"
            for r in found
        )  # fmt: skip
        interval = getattr(ablation.task(value).algo, ablation.algo).save_interval
        times = [
            summary[f"{which}_{unit}_to_bar"]
            for unit in ("minutes", "iterations")
            for which in ("median", "worst")
        ]
        held = "yes" if summary["every_seed_holds"] else "no"
        cells = [f"`{ablation.label(value)}`", interval, *times, held, per_seed]
        lines.append(f"| {' | '.join(map(str, cells))} |")
    return [*lines, ""]


def _mean_matrix(matrices: list[list[dict]]) -> list[dict]:
    """Cell-wise mean success of several seeds' terrain matrices."""
    return [
        {
            "type": cells[0]["type"],
            "level": cells[0]["level"],
            "success_rate": np.mean([c["success_rate"] for c in cells]),
        }
        for cells in zip(*matrices, strict=True)
    ]
