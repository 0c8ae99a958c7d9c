"""Headless Chromium loads the live viewer, the replay and the HTML replay: each canvas shows a scene,
and the robots, compared pixel by pixel with the same scene without them (same floor, same camera)."""

from __future__ import annotations

import os
import shutil
import subprocess
import threading
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from locomotion.config import for_play, load_task
from locomotion.env.env import LocomotionEnv
from locomotion.policy import bundled_policy, load_policy
from locomotion.rollout import Rollout
from locomotion.sim.scene import compile_xml
from locomotion.viewer.controls import Play, Quit
from locomotion.viewer.env_source import EnvSource
from locomotion.viewer.live import LiveViewer
from locomotion.viewer.replay import ReplayViewer, write_html
from locomotion.viewer.scene import add_floor
from locomotion.viewer.server import start_server

CHROMIUM = shutil.which("chromium")
if CHROMIUM is None and os.environ.get("LOCOMOTION_REQUIRE_BROWSER"):
    raise RuntimeError("LOCOMOTION_REQUIRE_BROWSER is set (as .ci/run sets it) but chromium is not installed")
# Elsewhere, without Debian's chromium, these tests are skipped, and say so.
pytestmark = pytest.mark.skipif(CHROMIUM is None, reason="needs Debian's chromium (.ci/run installs it)")

# Software WebGL, no GPU, nothing fetched from the network.
FLAGS = [
    "--headless",
    "--no-sandbox",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
    "--virtual-time-budget=4000",
    "--window-size=1280,720",
]


def screenshots(urls: dict[str, str], folder: Path) -> dict[str, np.ndarray]:
    """Each URL's page as RGB [720, 1280, 3], two browsers at a time."""

    def shoot(name: str) -> np.ndarray:
        path = folder / f"{name}.png"
        command = [CHROMIUM, *FLAGS, f"--user-data-dir={folder / name}", f"--screenshot={path}", urls[name]]
        for _ in range(3):  # on a busy machine software WebGL may not have drawn yet: shoot again
            subprocess.run(command, check=True, capture_output=True, timeout=180)
            image = np.asarray(Image.open(path).convert("RGB"), dtype=np.int16)
            if not blank(image):
                break
        return image

    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(zip(urls, pool.map(shoot, urls), strict=True))


def blank(image: np.ndarray) -> bool:
    """Nearly one colour: no scene drawn."""
    return image.std() <= 10 or len(np.unique(image.reshape(-1, 3), axis=0)) <= 100


def assert_robots_in_view(shot: np.ndarray, empty: np.ndarray, region: tuple[slice, slice], least: float):
    """Neither canvas is blank, and at least a fraction `least` of `region`'s pixels changed."""
    for image in (shot, empty):
        assert not blank(image), "a blank canvas"
    changed = np.abs(shot[region] - empty[region]).sum(-1) > 60  # [h, w]
    assert changed.mean() > least, f"only {changed.mean():.2%} of the region changed"


def empty_scene(model, camera: tuple[np.ndarray, np.ndarray]):
    """A server with the viewers' floor and `camera`, and no robots."""
    server = start_server("127.0.0.1", 0)
    add_floor(server.scene, "/floor", model, np.zeros(3))
    server.initial_camera.position, server.initial_camera.look_at = camera
    return server


def run_paused(viewer) -> threading.Thread:
    viewer.requests.put(Play(False))  # a still scene: the empty one matches it exactly
    loop = threading.Thread(target=viewer.run)
    loop.start()
    return loop


def test_the_live_viewer_shows_the_selected_robot_in_the_middle(tmp_path, server):
    env = LocomotionEnv(for_play(load_task("go1-flat")), 2, device="cpu")
    source = EnvSource(env, load_policy(bundled_policy("go1-flat"), env))
    viewer = LiveViewer(source, server)
    loop = run_paused(viewer)
    camera = (server.initial_camera.position, server.initial_camera.look_at)
    empty = empty_scene(compile_xml(source.scene_xml), camera)
    try:
        urls = {name: f"http://127.0.0.1:{s.get_port()}/" for name, s in (("live", server), ("empty", empty))}
        shots = screenshots(urls, tmp_path)
    finally:
        empty.stop()
        viewer.requests.put(Quit())
        loop.join(timeout=10)
    middle = (slice(216, 504), slice(384, 768))  # the camera looks at robot 0
    assert_robots_in_view(shots["live"], shots["empty"], middle, least=0.03)


def test_the_replay_and_its_html_page_show_both_files(tmp_path, server, recording):
    rollout = Rollout.load(recording)
    viewer = ReplayViewer([rollout, rollout], ["a", "b"], server)
    loop = run_paused(viewer)
    write_html([rollout, rollout], ["a", "b"], tmp_path / "replay.html")
    empty = empty_scene(compile_xml(rollout.scene_xml), viewer.scene.camera)
    try:
        urls = {
            "replay": f"http://127.0.0.1:{server.get_port()}/",
            "html": (tmp_path / "replay.html").as_uri(),  # no server behind it
            "empty": f"http://127.0.0.1:{empty.get_port()}/",
        }
        shots = screenshots(urls, tmp_path)
    finally:
        empty.stop()
        viewer.requests.put(Quit())
        loop.join(timeout=10)
    left_of_the_panel = (slice(144, 612), slice(192, 900))  # the camera frames both files
    for name in ("replay", "html"):
        assert_robots_in_view(shots[name], shots["empty"], left_of_the_panel, least=0.005)
