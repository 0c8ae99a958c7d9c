"""An ablation's plan: one config key's values × seeds, where their runs go, and the checks made
before any training (each variant's task and terms, and finished runs these settings did not train).
Apart from `ablate.py`, which runs it, so `locomotion ablate` answers bad input before the
simulator and the learners load.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from locomotion.algos import ALGORITHMS, DEFAULT_ALGORITHM
from locomotion.bar import Bar
from locomotion.config import TaskConfig, load_task
from locomotion.env.terms import check_terms
from locomotion.errors import UserInputError

DONE = "done.json"


@dataclass(frozen=True)
class Ablation:
    task_name: str
    key: str
    values: tuple[str, ...]
    seeds: int
    iterations: int | None
    minutes: float | None
    out: Path
    device: str
    num_envs: int
    overrides: tuple[str, ...] = ()  # `--set key=value` for every variant
    algo: str = DEFAULT_ALGORITHM  # a name in locomotion.algos.ALGORITHMS
    # `--bar`: each run's first checkpoint meeting it, found by evaluating every `bar_every`-th
    # checkpoint and refining; it changes no training, so a finished run is evaluated again for a new one
    bar: Bar | None = None
    bar_every: int = 1

    def label(self, value: str) -> str:
        return f"{self.key}={value}"

    def task(self, value: str) -> TaskConfig:
        return _variant_task(self.task_name, self.overrides, self.key, value)

    def run_dir(self, value: str, seed: int) -> Path:
        return self.out / "runs" / self.label(value).replace("/", "_") / f"seed_{seed}"

    def check(self) -> None:
        """Every variant's key, value and terms, then the finished runs: all before any training."""
        check_variants(self.task_name, self.overrides, self.key, self.values, self.algo)
        self.check_finished_runs()

    def check_finished_runs(self) -> None:
        """Refuse a finished run that its done.json says was trained with other settings."""
        for value in self.values:
            for seed in range(self.seeds):
                _check_finished_run(self, self.run_dir(value, seed))

    def settings(self) -> dict[str, Any]:
        """What every run shares besides the varied key and the seed (kept in done.json)."""
        return {
            "algo": self.algo,
            "overrides": list(self.overrides),
            "iterations": self.iterations,
            "minutes": self.minutes,
            "num_envs": self.num_envs,
        }


def _variant_task(task_name: str, overrides: tuple[str, ...], key: str, value: str) -> TaskConfig:
    """The task of the variant `key=value`: the overrides, then the varied key."""
    return load_task(task_name, (*overrides, f"{key}={value}"))


def check_variants(
    task_name: str, overrides: tuple[str, ...], key: str, values: tuple[str, ...], algo: str
) -> None:
    """Every variant's key, value and terms; unlike the finished runs, needs no device or env count."""
    for setting in (key, *(override.partition("=")[0].strip() for override in overrides)):
        table = setting.split(".")[1] if setting.startswith("algo.") else algo
        if table != algo and table in ALGORITHMS:  # each algorithm reads its own [algo.<name>]
            raise UserInputError(
                f"{setting}: the runs train {algo} (--algo), which does not read algo.{table}"
            )
    for value in values:
        check_terms(_variant_task(task_name, overrides, key, value))


def parse_vary(text: str) -> tuple[str, tuple[str, ...]]:
    """`KEY=V1,V2,...` -> (KEY, values); commas inside [...] belong to a value (`k=[0,1],[1,2]`)."""
    key, sep, rest = text.partition("=")
    values, depth, current = [], 0, ""
    for char in rest:
        depth += {"[": 1, "]": -1}.get(char, 0)
        if char == "," and depth == 0:
            values.append(current)
            current = ""
        else:
            current += char
    values.append(current)
    values = [v.strip() for v in values]
    if not sep or not key or len(values) < 2 or not all(values):
        raise UserInputError(f"--vary expects KEY=V1,V2[,...] with at least two values, got {text!r}")
    return key, tuple(values)


def _check_finished_run(ablation: Ablation, run_dir: Path) -> None:
    if not (run_dir / DONE).exists():
        return
    # done.json files from before --algo and --set existed hold no settings: PPO, no overrides
    recorded = json.loads((run_dir / DONE).read_text()).get("settings", {"algo": "ppo", "overrides": []})
    wanted = ablation.settings()
    differ = [key for key in recorded if recorded[key] != wanted.get(key)]
    if differ:
        was = ", ".join(f"{key} {recorded[key]!r}" for key in differ)
        now = ", ".join(f"{key} {wanted.get(key)!r}" for key in differ)
        raise UserInputError(
            f"{run_dir} was trained with {was}, not {now}: give another --out, or remove the folder"
        )
