"""`ablate`: train every variant × seed of one config key, evaluate each, and write a report.

    out/
      runs/<key>=<value>/seed_<s>/   a run directory each (+ eval/, done.json once finished)
      report.md, learning_curves.png, terrain_level.png, top_two_share.png, terrain_matrix.png

Runs go one after another in this process. A run without done.json (one a kill interrupted) is
started again from scratch; finished ones are skipped, so re-running the same command resumes. A
finished run trained with other settings (algorithm, `--set`, budget, envs) is refused, not reused.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from locomotion.ablation import DONE, Ablation
from locomotion.evaluate import eval_env, evaluate, save_terrain_matrix, terrain_matrix
from locomotion.figures import save_curves, save_heatmaps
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
                continue
            shutil.rmtree(run_dir, ignore_errors=True)  # `train` makes it afresh
            _train_and_evaluate(ablation, value, seed, run_dir)
    return write_report(ablation)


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


def _mean_std(values: list[float]) -> str:
    return f"{np.mean(values):.3f} ± {np.std(values):.3f}"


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
        "the intervention rate is the share of joint targets the safety filter changed, over training.",
        "",
    ]
    for title, name in figures:
        lines += [f"## {title[0].upper() + title[1:]}", "", f"![{title}]({name})", ""]
    metric_names = list(next(iter(done.values()))[0]["summary"])
    header = [
        "variant",
        "final mean return",
        "learning speed",
        "final terrain level",
        "final top-two share",
        "intervention rate",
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
        rate = "Safety/intervention_rate"
        interventions = [float(np.mean([v for *_, v in m[rate]])) for m in ms if rate in m]
        cells = [
            f"`{ablation.label(value)}`",
            *(_mean_std(x) if x else "-" for x in (final_return, speed, levels, top_two, interventions)),
        ]
        cells += [_mean_std([d["summary"][m] for d in done[value]]) for m in metric_names]
        lines.append("| " + " | ".join(cells) + " |")
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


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
