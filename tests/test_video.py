"""Videos of rollouts, rendered on the CPU (OSMesa) at a tiny size: the robot shows against the empty
scene, moves between frames, and the files decode."""

from __future__ import annotations

from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest

from locomotion.config import load_task
from locomotion.play import play
from locomotion.policy import bundled_policy
from locomotion.rollout import Rollout
from locomotion.video import Panel, VideoSettings
from tests.conftest import run_cli

SIZE = (64, 48)


@pytest.fixture(scope="module")
def gait(tmp_path_factory) -> Path:
    """30 steps of 2 go1-flat robots walking under the bundled policy."""
    _, rollout = play(load_task("go1-flat"), bundled_policy("go1-flat"), 2, 30, "cpu", record=True)
    assert rollout is not None
    path = tmp_path_factory.mktemp("video") / "gait.npz"
    rollout.save(path)
    return path


def empty_scene(gait: Path) -> np.ndarray:
    """The first frame's view with the robot's geoms hidden: floor, sky and label only."""
    panel = Panel(Rollout.load(gait), "gait", VideoSettings(*SIZE, robot=1))
    panel.model.geom_group[panel.model.geom_bodyid > 0] = 5  # a group MuJoCo does not draw by default
    try:
        return panel.render(0.0)
    finally:
        panel.close()


def test_replay_writes_an_mp4_of_the_robot_walking(gait, tmp_path):
    out = tmp_path / "gait.mp4"
    result = run_cli("replay", gait, "--video", out, "--resolution", "x".join(map(str, SIZE)), "--robot", "1")
    assert result.returncode == 0, result.stderr
    assert f"wrote {out}  (30 frames of 64x48)" in result.stdout
    frames = np.stack(imageio.mimread(out)).astype(float)  # decoded by imageio-ffmpeg
    assert frames.shape == (30, 48, 64, 3)
    empty = empty_scene(gait).astype(float)
    assert all(changed(frame, empty) > 0.01 for frame in frames)  # the robot is in every frame
    assert changed(frames[-1], frames[0]) > 0.002  # it walked: its legs and the floor under it moved


def changed(a: np.ndarray, b: np.ndarray) -> float:
    """The share of pixels that differ clearly (beyond the encoder's noise) between two images."""
    return float((np.abs(a - b).max(axis=-1) > 40).mean())


def test_play_writes_a_gif(tmp_path):
    out = tmp_path / "play.gif"
    result = run_cli(
        *("play", "go1-flat", "--device", "cpu", "--num-envs", "1", "--steps", "10"),
        *("--video", out, "--resolution", "32x24", "--fps", "25"),
    )
    assert result.returncode == 0, result.stderr
    frames = imageio.mimread(out)  # 10 steps at 50 Hz, shown at 25 frames/s
    assert len(frames) == 5 and frames[0].shape[:2] == (24, 32)


@pytest.mark.parametrize(
    ("words", "env", "message"),
    [
        (["--video", "{out}.avi"], {}, "the file name must end in .mp4 or .gif"),
        (["--video", "{out}.mp4", "--resolution", "65x48"], {}, "even numbers >= 16"),
        (["--video", "{out}.mp4", "--robot", "2"], {}, "--robot 2: gait holds robots 0..1"),
        (["--video", "{out}.mp4"], {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "egl"}, "MUJOCO_GL='osmesa'"),
        (["--video", "{out}.mp4", "--html", "{out}.html"], {}, "give --html or --video"),
    ],
)
def test_bad_video_input_is_one_line_and_writes_nothing(gait, tmp_path, words, env, message):
    out = tmp_path / "out"
    result = run_cli("replay", gait, *(w.format(out=out) for w in words), env=env)
    assert result.returncode == 2 and message in result.stderr, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not list(tmp_path.iterdir())


def test_a_missing_renderer_names_the_package():
    result = run_cli(
        "replay", "x.npz", "--video", "x.mp4", env={"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "egl"}
    )
    assert result.returncode == 2 and "libosmesa6" in result.stderr, result.stderr
