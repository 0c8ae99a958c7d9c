"""Bad input: one line naming the bad value, exit code 2, no traceback, nothing lost."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import textwrap
import zipfile

import pytest
import torch

from locomotion.cli import EXIT_BROKEN_PIPE, build_parser, main
from locomotion.errors import LearnerDiverged, UserInputError
from locomotion.train.checkpoint import load_checkpoint
from locomotion.train.logger import ProgressLogger
from tests.conftest import RunsCode, run_cli


def assert_one_line_error(result, command: str, message: str) -> None:
    assert result.returncode == 2, (result.stdout, result.stderr)
    errors = [line for line in result.stderr.splitlines() if line.startswith(f"locomotion {command}: error:")]
    assert len(errors) == 1 and message in errors[0], result.stderr
    assert "Traceback" not in result.stderr and "usage:" not in result.stderr


def assert_main_error(capsys, argv: list, message: str) -> None:
    """`locomotion ARGV` run in this process (the test's imports are loaded already): exit code 2 and
    one line on stderr, the error, naming `message`."""
    assert main([str(arg) for arg in argv]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"locomotion {argv[0]}: error: "), lines
    assert message in lines[0], lines


# Bad input, each in a fresh process as a user runs it, so the exit code checked is the process's own:
# through argparse's SystemExit (algorithm, env count, port) and through our errors (a --set value's
# type, no CUDA). The lists below run in one process.
CASES = [
    (
        "wrong type",
        ["train", "go1-flat", "--set", "commands.heading=often", "--device", "cpu"],
        "commands.heading: expected true or false, got 'often'",
    ),
    (
        "no CUDA",
        ["bench", "--device", "cuda"],
        "--device cuda was asked for, but no CUDA device is available",
    ),
    (
        "unknown algorithm",
        ["train", "go1-flat", "--algo", "dqn", "--device", "cpu"],
        "argument --algo: invalid choice: 'dqn'",
    ),
    ("zero envs", ["train", "go1-flat", "--num-envs", "0"], "argument --num-envs: must be >= 1, got 0"),
    ("port out of range", ["replay", "a.npz", "--port", "70000"], "must be in 0..65535, got 70000"),
]


@pytest.mark.parametrize(("case", "argv", "message"), CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_one_line(case, argv, message):
    if case == "no CUDA" and torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    assert_one_line_error(run_cli(*argv), argv[0], message)


# Bad input to train, play, eval, export, bench, replay, ablate and terrain, a part of its error line,
# and the modules it must not load: a bad name, path, file, output or term parameter is answered before
# Warp's kernels, rsl_rl, tensordict and onnx load (about 5 s on CI's machine), and before any folder
# is made.
_HEAVY = ["mujoco_warp", "rsl_rl", "tensordict", "onnx"]
_BAD_TERM = "rewards.feet_air_time.threshold"
# the test makes a_file, an empty file, a_run, a folder with a config.json, and old, one with a model_0.pt
_NOT_A_FOLDER = "a_file is a file, not a directory"
_BAD_INPUT = [
    (["replay", "nowhere.npz"], "Rollout file not found: nowhere.npz", ["torch", *_HEAVY]),
    (
        ["replay", "gait.npz", "--html", "."],
        "is a directory; give a file name ending in .html",
        ["torch", *_HEAVY],
    ),
    (["train", "go1-flatt"], "Unknown task 'go1-flatt'. Did you mean 'go1-flat'?", ["torch", *_HEAVY]),
    (
        ["train", "go1-flat", "--set", "comands.heading=true"],
        "Unknown key 'comands'. Did you mean 'commands'?",
        ["torch", *_HEAVY],
    ),
    (["train", "--resume", "no/such/run"], "not a run directory", _HEAVY),
    (["train", "go1-flat", "--run-dir", "a_file"], _NOT_A_FOLDER, _HEAVY),
    (["train", "go1-flat", "--run-dir", "a_run"], "a_run already holds a run", _HEAVY),
    (["train", "go1-flat", "--run-dir", "old"], "old already holds checkpoints (model_*.pt)", _HEAVY),
    (
        ["train", "go1-flat", "--set", "rewards.feet_air_time.wieght=1"],
        "Unknown parameter 'rewards.feet_air_time.wieght'",
        _HEAVY,
    ),
    (["train", "go1-flat", "--set", f"{_BAD_TERM}=abc"], f"{_BAD_TERM}: expected a number", _HEAVY),
    (
        ["play", "go1-flat", "--checkpoint", "nowhere/model_9.pt"],
        "Checkpoint not found: nowhere/model_9.pt",
        _HEAVY,
    ),
    (["play", "go1-flat", "--record", "gait.txt"], "gait.txt: the file name must end in .npz", _HEAVY),
    (["eval", "go1-flat", "--checkpoint", "nowhere.pt"], "Checkpoint not found: nowhere.pt", _HEAVY),
    (["eval", "go1-flat", "--json", "."], "is a directory; give a file name ending in .json", _HEAVY),
    (["eval", "go1-flat", "--terrain", "stair:step_height=0.1"], "Unknown terrain type 'stair'", _HEAVY),
    (["eval", "go1-flat", "--num-envs", "2"], "--num-envs 2 is fewer than the 9 eval commands", _HEAVY),
    (["eval", "go1-flat", "--terrain-matrix"], "Task 'go1-flat' has no terrain grid", _HEAVY),
    (
        ["eval", "go1-flat", "--terrain", "slope_up:degrees=25", "--out", "held-out"],
        "--out held-out names the --terrain-matrix folder; this report goes to --json FILE",
        _HEAVY,
    ),
    (
        ["eval", "go1-flat", "--terrain-matrix", "--json", "matrix.json"],
        "--json matrix.json: --terrain-matrix writes its CSV, JSON and heatmap to --out FOLDER",
        _HEAVY,
    ),
    (["export", "nowhere.pt"], "Checkpoint not found: nowhere.pt", _HEAVY),
    (["export", "model_1.pt", "--out", "a_file"], _NOT_A_FOLDER, _HEAVY),
    (["terrain", "go1-rough", "--png", "a_file/t.png"], _NOT_A_FOLDER, _HEAVY),
    (["bench", "--robot", "nobot"], "Unknown robot 'nobot'", _HEAVY),
    (["bench", "--device", "cuda:abc"], "Unknown device 'cuda:abc'", _HEAVY),
    (["ablate", "go1-flat", "--vary", "terain.curriculum=true,false"], "Unknown key 'terain'", _HEAVY),
    (["ablate", "go1-flat", "--vary", "sim.decimation=2,4", "--set", "comands.x=1"], "key 'comands'", _HEAVY),
    (["ablate", "go1-flat", "--vary", f"{_BAD_TERM}=0.5,abc"], f"{_BAD_TERM}: expected a number", _HEAVY),
    (["ablate", "go1-flat", "--vary", "sim.decimation=2,4", "--out", "a_file"], _NOT_A_FOLDER, _HEAVY),
    (["ablate", "go1-flat", "--vary", "sim.decimation=2,4", "--bar", "0.15,0.2"], "got '0.15,0.2'", _HEAVY),
    (
        ["ablate", "go1-flat", "--vary", "sim.decimation=2,4", "--bar-every", "3"],
        "--bar-every 3 is for --bar",
        _HEAVY,
    ),
    (
        ["ablate", "go1-flat", "--vary", "sim.decimation=2,4", "--bar-every", "1"],
        "--bar-every 1 is for --bar",
        _HEAVY,
    ),
    (
        ["ablate", "go1-flat", "--vary", "sim.decimation=2,4", "--bar", "0.1,0.2,2"],
        "FALLS 2 must be in [0, 1]",
        _HEAVY,
    ),
    (
        ["ablate", "go1-flat", "--vary", "algo.td3.twin_critics=true,false"],
        "algo.td3.twin_critics: the runs train ppo (--algo), which does not read algo.td3",
        _HEAVY,
    ),
    (
        [
            "ablate",
            "go1-flat",
            "--algo",
            "ddpg",
            "--vary",
            "sim.decimation=2,4",
            "--set",
            "algo.td3.tau=0.01",
        ],
        "algo.td3.tau: the runs train ddpg (--algo), which does not read algo.td3",
        _HEAVY,
    ),
]
# All in one fresh process, so a module stays loaded once imported: the torch-free cases come first.
_RUN_IN_ORDER = """
import json, sys
from locomotion.cli import main

for words, _, must_not_load in json.loads(sys.argv[1]):
    print(" ".join(words), main(words), [m for m in must_not_load if m in sys.modules])
"""


def test_bad_input_is_answered_before_the_work_loads(tmp_path):
    (tmp_path / "a_file").write_text("")
    (tmp_path / "a_run").mkdir()
    (tmp_path / "a_run" / "config.json").write_text("{}")
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "model_0.pt").write_text("someone's weights")
    result = subprocess.run(
        [sys.executable, "-c", _RUN_IN_ORDER, json.dumps(_BAD_INPUT)],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == [f"{' '.join(words)} 2 []" for words, _, _ in _BAD_INPUT]
    # one error line per case and nothing else: no traceback, usage text or warning
    for (words, message, _), line in zip(_BAD_INPUT, result.stderr.splitlines(), strict=True):
        assert line.startswith(f"locomotion {words[0]}: error: ") and message in line, line
    # no run dir or report folder was made, nothing was written into a_run or old
    made = sorted(path.relative_to(tmp_path).as_posix() for path in tmp_path.rglob("*"))
    assert made == ["a_file", "a_run", "a_run/config.json", "old", "old/model_0.pt"]
    assert (tmp_path / "a_run" / "config.json").read_text() == "{}"
    assert (tmp_path / "old" / "model_0.pt").read_text() == "someone's weights"


def test_corrupt_and_foreign_checkpoints(tmp_path, capsys):
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a zip file at all")
    assert_main_error(capsys, ["export", corrupt], "is not a readable checkpoint")
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(3)}, foreign)
    assert_main_error(capsys, ["export", foreign], "is not a locomotion checkpoint")


def test_a_pickle_that_runs_code_is_refused(tmp_path, capsys):
    evil = tmp_path / "evil.pt"
    marker = tmp_path / "ran"
    torch.save({"actor_state_dict": RunsCode(marker), "meta": {}}, evil)
    assert_main_error(capsys, ["export", evil], "is not a readable checkpoint")
    assert not marker.exists()


def test_an_exported_policy_is_not_taken_for_a_checkpoint(tmp_path, capsys):
    exported = tmp_path / "policy.pt2"
    linear = torch.nn.Linear(2, 2)
    torch.export.save(torch.export.export(linear, (torch.zeros(2, 2),)), exported)
    argv = ["play", "go1-flat", "--checkpoint", exported, "--device", "cpu"]
    assert_main_error(capsys, argv, "is an exported policy, not a training checkpoint")
    older = tmp_path / "policy.pt"  # a TorchScript export of earlier versions: a zip holding code/
    with zipfile.ZipFile(older, "w") as archive:
        archive.writestr("policy/code/__torch__.py", "")
    with pytest.raises(UserInputError, match="is an exported policy, not a training checkpoint"):
        load_checkpoint(older)


def test_checkpoints_are_never_overwritten(trained_run, tmp_path, capsys):
    named_like_an_export = tmp_path / "policy.pt2"
    named_like_an_export.write_bytes((trained_run / "model_1.pt").read_bytes())
    assert_main_error(capsys, ["export", named_like_an_export], "export would overwrite its checkpoint")
    assert named_like_an_export.read_bytes() == (trained_run / "model_1.pt").read_bytes()


def test_resuming_a_run_with_a_broken_run_json_is_one_line(trained_run, tmp_path, capsys):
    (tmp_path / "config.json").write_bytes((trained_run / "config.json").read_bytes())
    (tmp_path / "run.json").write_text("{not json")
    assert_main_error(capsys, ["train", "--resume", tmp_path, "--device", "cpu"], "cannot read its run.json")


def test_a_checkpoint_from_another_robot_does_not_load(trained_run, capsys):
    argv = ["play", "g1-flat", "--checkpoint", trained_run / "model_1.pt", "--device", "cpu", "--steps", "1"]
    assert_main_error(capsys, argv, "The checkpoint's")


def test_training_into_an_existing_run_is_refused(trained_run, capsys):
    before = sorted(p.name for p in trained_run.iterdir())
    argv = ["train", "go1-flat", "--run-dir", trained_run, "--device", "cpu", "--iterations", "1"]
    assert_main_error(capsys, argv, "already holds a run: continue it with --resume")
    assert sorted(p.name for p in trained_run.iterdir()) == before


def test_a_diverged_learner_stops_with_a_clear_message():
    logger = ProgressLogger.__new__(ProgressLogger)  # the check runs before any logging state is used
    with pytest.raises(LearnerDiverged, match=r"diverged at iteration 7: non-finite losses \{'value': nan\}"):
        logger.log(7, 0, 10, 0.1, 0.1, {"value": math.nan, "surrogate": 0.1}, 1e-3, torch.ones(1), {})


def help_text(command: str, capsys) -> str:
    """`locomotion COMMAND --help`, as printed, with the wrapping undone."""
    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args([command, "--help"])
    assert exit_.value.code == 0
    return " ".join(capsys.readouterr().out.split())


def test_help_shows_every_flag_with_defaults(capsys):
    words = help_text("train", capsys)
    for flag in (
        "--num-envs",
        "--iterations",
        "--minutes",
        "--device",
        "--seed",
        "--run-dir",
        "--set",
        "--resume",
    ):
        assert flag in words
    assert "randomization (default: 0)" in words and "PPO iterations (default: 1000)" in words
    flags = {
        "play": (
            "--checkpoint",
            "--num-envs",
            "--steps",
            "--record",
            "--device",
            "--viewer",
            "--port",
            "--host",
        ),
        "eval": ("--checkpoint", "--num-envs", "--device", "--terrain-matrix"),
        "export": ("--out",),
        "sim2sim": ("--command", "--seconds", "--warmup", "--action-delay", "--viewer"),
        "ablate": (
            "--vary",
            "--seeds",
            "--algo",
            "--minutes",
            "--iterations",
            "--out",
            "--device",
            "--num-envs",
            "--set",
            "--bar",
            "--bar-every",
        ),
    }
    for command, expected in flags.items():
        words = help_text(command, capsys)
        assert all(flag in words for flag in expected), command


def test_list_shows_tasks_and_robots():
    result = run_cli("list")
    assert result.returncode == 0
    assert (
        "go1-flat" in result.stdout and "g1-flat" in result.stdout and "12 actuated joints" in result.stdout
    )


BAD_VALUES = [
    ("episode_length_s=-5", "episode_length_s must be > 0, got -5.0"),
    ("algo.ppo.save_interval=0", "algo.ppo.save_interval must be >= 1, got 0"),
    ("sim.dt=0", "sim.dt must be > 0, got 0.0"),
    ("algo.ppo.num_mini_batches=0", "algo.ppo.num_mini_batches must be >= 1, got 0"),
    ("algo.ppo.num_steps_per_env=0", "algo.ppo.num_steps_per_env must be >= 1, got 0"),
    ("algo.ppo.learning_rate=-1", "algo.ppo.learning_rate must be > 0, got -1.0"),
    ("sim.action_delay=[5,0]", "sim.action_delay must be [lo, hi] with 0 <= lo <= hi, got [5, 0]"),
    ("episode_length_s=nan", "episode_length_s: expected a finite number, got nan (float)"),
    ("algo.ppo.activation=sigmoidal", "algo.ppo.activation: 'sigmoidal' is not one of ['elu', 'selu'"),
    ("observations.policy.history=0", "observations.policy.history must be >= 1, got 0"),
    ("commands.lin_vel_x=[1,-1]", "commands.lin_vel_x must be [lo, hi] with lo <= hi, got [1.0, -1.0]"),
    (
        "randomization.friction=[-1,0]",
        "randomization.friction must be [lo, hi] with 0 <= lo <= hi, got [-1.0, 0.0]",
    ),
    ("rewards.track_lin_vel_xy.std=0", "rewards.track_lin_vel_xy.std must be > 0, got 0.0"),
    ("safety.position_alpha=0", "safety.position_alpha must be in (0, 1], got 0.0"),
    (
        "algo.ppo.num_mini_batches=1000",
        "algo.ppo.num_mini_batches must be <= num_envs × num_steps_per_env = 96",
    ),
]


@pytest.mark.parametrize(("setting", "message"), BAD_VALUES, ids=[s for s, _ in BAD_VALUES])
def test_a_value_out_of_range_is_one_line_before_any_run_dir(tmp_path, capsys, setting, message):
    run_dir = tmp_path / "runs" / "go1"
    argv = ["train", "go1-flat", "--device", "cpu", "--num-envs", "4", "--run-dir", str(run_dir)]
    assert_main_error(capsys, [*argv, "--set", setting], message)
    assert not (tmp_path / "runs").exists()


def test_minutes_must_be_finite(capsys):
    for minutes, code in (("inf", 2), ("nan", 2), ("0", 2)):
        with pytest.raises(SystemExit) as exit_:
            main(["train", "go1-flat", "--minutes", minutes])
        assert exit_.value.code == code
        message = f"locomotion train: error: argument --minutes: must be a finite number > 0, got {minutes}"
        assert capsys.readouterr().err.splitlines() == [f"{message} (see locomotion train --help)"]


def test_a_closed_stdout_pipe_exits_quietly():
    listing = subprocess.Popen(
        [sys.executable, "-m", "locomotion", "list"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    listing.stdout.close()  # as `| head` does once it has its lines; here before the first
    _, stderr = listing.communicate(timeout=120)
    assert listing.returncode == EXIT_BROKEN_PIPE == 141
    assert stderr.decode() == ""


# Run in one process inside a folder that cannot be written: each call's exit code and stderr.
_READ_ONLY_CALLS = textwrap.dedent(
    """
    import contextlib, io, json, sys
    from locomotion.cli import main
    results = []
    for argv in json.loads(sys.argv[1]):
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            code = main(argv)
        results.append([code, err.getvalue()])
    print(json.dumps(results))
    """
)


def _in_read_only_folder(folder, calls: list[list[str]]) -> list[tuple[int, str]]:
    """Run `locomotion` `calls` with `folder` read-only: a read-only bind mount of it in a mount
    namespace of our own (which root needs, whom permissions do not stop), or else its permissions."""
    command = [sys.executable, "-c", _READ_ONLY_CALLS, json.dumps(calls)]
    if os.geteuid() == 0:
        if shutil.which("unshare") is None:
            pytest.skip("running as root without unshare: no way to make a folder read-only")
        mount = f'mount --bind {folder} {folder} && mount -o remount,bind,ro {folder} && exec "$@"'
        command = ["unshare", "--map-root-user", "--mount", "sh", "-c", mount, "sh", *command]
    else:
        folder.chmod(0o555)
    try:
        result = subprocess.run(command, capture_output=True, text=True, timeout=300)
    finally:
        folder.chmod(0o755)
    if result.returncode != 0 and "unshare" in result.stderr:
        pytest.skip(f"cannot make a read-only mount here: {result.stderr.strip()}")
    assert result.returncode == 0, result.stderr
    return [(code, err) for code, err in json.loads(result.stdout.splitlines()[-1])]


def test_outputs_on_a_read_only_folder_fail_before_any_work(trained_run, tmp_path):
    folder = tmp_path / "shared"
    shutil.copytree(trained_run, folder / "run")
    reason = "Read-only file system" if os.geteuid() == 0 else "Permission denied"
    calls = {
        "train": ["train", "go1-flat", "--device", "cpu", "--run-dir", str(folder / "new")],
        "resume": ["train", "--resume", str(folder / "run"), "--device", "cpu"],
        "export": ["export", str(folder / "run" / "model_1.pt")],
        "export --out": ["export", str(trained_run / "model_1.pt"), "--out", str(folder / "export")],
        "play --record": ["play", "go1-flat", "--record", str(folder / "gait.npz"), "--device", "cpu"],
    }
    where = {
        "train": (folder / "new", folder),
        "resume": (folder / "run", folder / "run"),
        "export": (folder / "run", folder / "run"),
        "export --out": (folder / "export", folder),
        "play --record": (folder / "gait.npz", folder),
    }
    before = sorted(p.relative_to(folder) for p in folder.rglob("*"))
    for name, (code, err) in zip(calls, _in_read_only_folder(folder, list(calls.values())), strict=True):
        path, parent = where[name]
        command = calls[name][0]
        assert code == 2, (name, err)
        assert err.splitlines() == [
            f"locomotion {command}: error: {path} cannot be written: {parent}: {reason}"
        ], name
    assert sorted(p.relative_to(folder) for p in folder.rglob("*")) == before
