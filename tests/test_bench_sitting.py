"""tools/bench_sitting.py: the order of a sitting, that a repeated command resumes it, that a failed
run is recorded and the sitting goes on, and the ratio its table reports."""

import argparse
import subprocess
import sys

import pytest

from tests.conftest import TOOLS, load_tool

sitting_tool = load_tool("bench_sitting")
TOOL = TOOLS / "bench_sitting.py"


def test_each_checkout_runs_each_case_and_go1_flat_alternates_baseline_head_head_baseline():
    runs = [run for run in sitting_tool.plan() if isinstance(run, sitting_tool.Run)]
    assert [run.checkout for run in runs[:4]] == ["baseline", "head", "head", "baseline"]
    assert len({run.key for run in runs}) == len(runs)
    cases = {(run.task, run.num_envs) for run in runs}
    assert {("g1-flat", 4096), ("go1-rough", 4096), ("go1-flat", 32768)} <= cases
    for case in cases:
        assert {run.checkout for run in runs if (run.task, run.num_envs) == case} == {"baseline", "head"}


class CutOff(BaseException):
    """The machine taken back mid-run: nothing is written."""


def test_a_repeat_runs_what_is_left_and_what_failed_on_the_same_machine_only(tmp_path, monkeypatch):
    planned = [run.key for run in sitting_tool.plan()]
    # the second run fails; during the third the device call's time runs out
    faults = {planned[1]: SystemExit("train failed (1): out of memory"), planned[2]: CutOff()}
    calls: list[str] = []

    def execute(run, baseline, iterations, skip):
        calls.append(run.key)
        if run.key in faults:
            raise faults.pop(run.key)
        return {"env_steps_per_s": 1000, "collection_steps_per_s": 2000, "seconds_to_iteration_0": 9.0}

    monkeypatch.setattr(sitting_tool, "execute", execute)
    monkeypatch.setattr(sitting_tool, "machine", lambda: {"card": "H100", "host": "a"})
    args = argparse.Namespace(out=tmp_path / "s.jsonl", baseline=tmp_path, iterations=3, skip=1)
    with pytest.raises(CutOff):
        sitting_tool.sitting(args)
    rows = sitting_tool.read_rows(args.out)
    assert [row["key"] for row in rows] == calls[:2]
    assert "error" not in rows[0] and "out of memory" in rows[1]["error"]
    assert rows[0]["card"] == "H100" and rows[0]["iterations"] == 3
    calls.clear()
    sitting_tool.sitting(args)
    assert calls == planned[1:]  # the failed run and the interrupted one again, and the rest
    assert [row["key"] for row in sitting_tool.read_rows(args.out)] == planned[:2] + planned[1:]
    assert f"failed: {planned[1]}" not in sitting_tool.table(sitting_tool.read_rows(args.out))
    for change, named in ((lambda: {"card": "H200", "host": "a"}, "card 'H100', not 'H200'"),
                          (lambda: {"card": "H100", "host": "b"}, "host 'a', not 'b'")):  # fmt: skip
        monkeypatch.setattr(sitting_tool, "machine", change)
        with pytest.raises(SystemExit, match=named):
            sitting_tool.sitting(args)
    monkeypatch.setattr(sitting_tool, "machine", lambda: {"card": "H100", "host": "a"})
    with pytest.raises(SystemExit, match="iterations 3, not 4"):
        sitting_tool.sitting(argparse.Namespace(**vars(args) | {"iterations": 4}))


def test_the_table_gives_heads_mean_over_the_baselines_mean():
    def row(checkout, rate, task="go1-flat"):
        case = {"key": f"{checkout} {task} {rate}", "checkout": checkout, "task": task, "num_envs": 4096}
        return case | {
            "env_steps_per_s": rate,
            "collection_steps_per_s": 2 * rate,
            "seconds_to_iteration_0": 9.5,
        }

    rows = [row("baseline", 100_000), row("head", 300_000), row("head", 330_000), row("baseline", 120_000)]
    rows.append(row("head", 50_000, task="g1-flat"))
    rows.append({"key": "bench go1 4096", "robot": "go1", "num_envs": 4096, "env_steps_per_s": 900_000})
    rows.append({"key": "baseline g1-flat 4096 0 ", "checkout": "baseline", "task": "g1-flat", "error": "x"})
    text = sitting_tool.table(rows)
    go1 = next(line for line in text.splitlines() if line.startswith("| go1-flat"))
    assert "| 100,000, 120,000 | 300,000, 330,000 | 2.86× | 600,000, 660,000 |" in go1  # 315,000 / 110,000
    g1 = next(line for line in text.splitlines() if line.startswith("| g1-flat"))
    assert "| - | 50,000 | - |" in g1  # its baseline failed: no ratio
    assert "900,000 env steps/s" in text and "failed: baseline g1-flat 4096 0" in text


def test_a_baseline_that_is_not_a_checkout_is_one_line(tmp_path):
    command = [sys.executable, str(TOOL), "--out", str(tmp_path / "s.jsonl"), "--baseline"]
    result = subprocess.run([*command, str(tmp_path / "nowhere")], capture_output=True, text=True)
    assert result.returncode == 2 and f"--baseline {tmp_path / 'nowhere'} is not a checkout" in result.stderr
    assert not (tmp_path / "s.jsonl").exists()
