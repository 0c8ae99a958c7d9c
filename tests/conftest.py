"""Shared fixtures. Scenes compile once per session; Warp's kernel cache makes each BatchedSim cheap."""

from __future__ import annotations

import csv
import importlib.util
import os
import signal
import subprocess
import sys
import time
import types
from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pytest
import torch
import torch.nn.functional as F

from locomotion import deploy
from locomotion.config import for_play
from locomotion.env.env import LocomotionEnv
from locomotion.policy import bundled_policy, load_policy
from locomotion.robot import load_robot
from locomotion.sim.scene import Scene, build_scene
from locomotion.train.checkpoint import load_checkpoint

# A robot of a user's own, in MuJoCo Menagerie's conventions, with a task file of its own (tests/robots/).
QUAD_DIR = Path(__file__).resolve().parent / "robots" / "quad"
QUAD_ROBOT = QUAD_DIR / "quad.toml"
QUAD_TASK = QUAD_DIR / "quad-flat.toml"


@pytest.fixture(scope="session")
def quad_scene() -> Scene:
    return build_scene(load_robot(QUAD_ROBOT))


@pytest.fixture(scope="session")
def go1_scene() -> Scene:
    return build_scene(load_robot("go1"))


@pytest.fixture(scope="session")
def g1_scene() -> Scene:
    return build_scene(load_robot("g1"))


@pytest.fixture(scope="session", params=["go1", "g1"])
def robot_scene(request, go1_scene, g1_scene) -> Scene:
    """Each bundled robot's scene in turn."""
    return {"go1": go1_scene, "g1": g1_scene}[request.param]


# Simulator tests run on the CPU everywhere, and on CUDA too where a GPU is present.
DEVICES = ["cpu", *(["cuda"] if torch.cuda.is_available() else [])]


@pytest.fixture(params=DEVICES)
def device(request) -> str:
    return request.param


def run_cli(
    *args: str, cwd=None, timeout: float = 300, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """Run `locomotion ARGS` as a user would, in a fresh process (with `env` added to the environment)."""
    return subprocess.run(
        [sys.executable, "-m", "locomotion", *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env=os.environ | (env or {}),
    )


TOOLS = Path(__file__).resolve().parent.parent / "tools"


def load_tool(name: str) -> types.ModuleType:
    """tools/NAME.py as a module, for tests of its functions (registered in sys.modules, where
    dataclasses look their module up)."""
    spec = importlib.util.spec_from_file_location(name, TOOLS / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = sys.modules[name] = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


# Training that takes a fraction of a second per iteration on the CPU: small networks, short rollouts,
# one update per iteration. For tests of what happens around iterations, not of learning.
FAST_PPO_SETTINGS = (
    "algo.ppo.num_steps_per_env=4",
    "algo.ppo.actor_hidden_dims=[32, 32]",
    "algo.ppo.critic_hidden_dims=[32, 32]",
    "algo.ppo.num_learning_epochs=1",
    "algo.ppo.num_mini_batches=1",
)


def as_cli_settings(settings: tuple[str, ...]) -> tuple[str, ...]:
    """`--set KEY=VALUE` for each of `settings`, as the CLI takes them."""
    return tuple(arg for setting in settings for arg in ("--set", setting))


FAST_PPO = as_cli_settings(FAST_PPO_SETTINGS)


def start_cli(*args: str, logs: Path) -> subprocess.Popen:
    """Start `locomotion ARGS` in a fresh process, its stdout and stderr going (unbuffered) to
    `logs`/stdout and `logs`/stderr, to be read while it runs."""
    logs.mkdir(parents=True, exist_ok=True)
    with open(logs / "stdout", "w") as out, open(logs / "stderr", "w") as err:
        return subprocess.Popen(
            [sys.executable, "-m", "locomotion", *map(str, args)],
            stdout=out,
            stderr=err,
            env=os.environ | {"PYTHONUNBUFFERED": "1"},
            # As at a terminal. A suite run as a background job inherits SIGINT ignored, and so would
            # the command, which Ctrl-C could then not stop.
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )


def wait_until(done: Callable[[], bool], process: subprocess.Popen, what: str, timeout: float = 180) -> None:
    """Poll `done` every 20 ms until it holds; fail if the process exits first or time runs out."""
    deadline = time.monotonic() + timeout
    while not done():
        assert process.poll() is None, f"the process exited (code {process.returncode}) before {what}"
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.02)


def logged_iterations(run_dir: Path, tag: str = "Loss/value") -> list[int]:
    """The iterations of `tag`'s rows in metrics.csv, in file order (complete lines only)."""
    path = run_dir / "metrics.csv"
    if not path.exists():
        return []
    lines = [line for line in path.read_text().splitlines(keepends=True) if line.endswith("\n")]
    return [int(row["iteration"]) for row in csv.DictReader(lines) if row["tag"] == tag]


class RunsCode:
    """Unpickling this creates the file `marker`: what a checkpoint from someone else must never do."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory) -> Path:
    """A 2-iteration go1-flat run on the CPU, shared by the tests of what uses its checkpoint."""
    run_dir = tmp_path_factory.mktemp("runs") / "go1"
    result = run_cli(
        "train", "go1-flat", "--device", "cpu", "--num-envs", "8", "--iterations", "2", "--run-dir", run_dir
    )
    assert result.returncode == 0, result.stderr
    return run_dir


@pytest.fixture(scope="session")
def go1_export(tmp_path_factory) -> Path:
    """The bundled go1-flat policy, exported as a user exports it."""
    out = tmp_path_factory.mktemp("export") / "go1-flat"
    result = run_cli("export", bundled_policy("go1-flat"), "--out", out)
    assert result.returncode == 0, result.stderr
    return out


def assert_runner_matches_env(checkpoint: Path, export_dir: Path, steps: int = 100) -> None:
    """For one world and `steps` policy steps of the env (the checkpoint's task, as played), the
    runner's observation of the same state (qpos, qvel, last action, command) equals the env's, and
    its ONNX actions for it equal the torch policy's."""
    task = load_checkpoint(checkpoint)["meta"].task
    env = LocomotionEnv(for_play(task), 1, device="cpu")
    policy = load_policy(checkpoint, env)
    controller = deploy.load_export(export_dir)
    model = controller.scene.model
    data = mujoco.MjData(model)
    for step in range(steps):
        data.qpos[:], data.qvel[:] = env.sim.qpos[0].numpy(), env.sim.qvel[0].numpy()
        mujoco.mj_forward(model, data)
        controller.last_action = env.actions[0].numpy()
        obs = controller.observe(data, env.commands.value[0].numpy())
        np.testing.assert_allclose(
            obs, env.obs["policy"][0].numpy(), rtol=0, atol=1e-5, err_msg=f"step {step}"
        )
        actions = policy(env.obs)
        np.testing.assert_allclose(
            controller.act(obs), actions[0].numpy(), rtol=0, atol=1e-5, err_msg=f"step {step}"
        )
        result = env.step(actions)
        if bool(result.terminated[0] | result.truncated[0]):
            controller.reset()  # the env started a new episode: a fresh history


def actions_from_weights(checkpoint: dict, obs: torch.Tensor, num_actions: int) -> np.ndarray:
    """The actor's deterministic actions [B, |A|] for flat policy observations [B, d], worked out in
    float64 from the checkpoint's raw weights, apart from the loader that play and export share.

    x̂ = (x − μ) / (σ + 0.01) (rsl_rl's normalizer, or ours with σ = √σ²), then the MLP's affine layers
    with the task's activation between them. PPO acts with the last layer's mean; SAC and TD3 with
    bound · tanh of its first |A| outputs.
    """
    weights = {k: v.double() for k, v in checkpoint["actor_state_dict"].items()}
    task, algo = checkpoint["meta"].task, checkpoint["meta"].algo
    cfg = getattr(task.algo, algo)
    x = obs.double()
    if algo == "ppo":
        prefix = "mlp."
        if "obs_normalizer._mean" in weights:
            x = (x - weights["obs_normalizer._mean"]) / (weights["obs_normalizer._std"] + 0.01)
    else:
        prefix = "net."
        if "normalizer.mean" in weights:
            x = (x - weights["normalizer.mean"]) / (weights["normalizer.var"].sqrt() + 0.01)
    activation = {"relu": F.relu, "elu": F.elu, "silu": F.silu, "tanh": torch.tanh}[cfg.activation]
    layers = sorted({int(key.split(".")[1]) for key in weights if key.startswith(prefix)})
    for i, layer in enumerate(layers):
        x = x @ weights[f"{prefix}{layer}.weight"].T + weights[f"{prefix}{layer}.bias"]
        if i < len(layers) - 1:
            x = activation(x)
    if algo != "ppo":
        x = cfg.action_bound * torch.tanh(x[:, :num_actions])
    return x.numpy()
