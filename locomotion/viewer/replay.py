"""Replay of rollout files in the browser, side by side, with a timeline; and as a self-contained HTML page.

Threads, as in the live viewer: GUI callbacks only put requests on `requests`; `run()` owns the
playback state and applies them between frames.
"""

from __future__ import annotations

import queue
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import viser

from locomotion.rollout import Rollout
from locomotion.sim.scene import GROUND, compile_xml
from locomotion.viewer.controls import (
    Follow,
    Play,
    Quit,
    Select,
    Speed,
    Ticker,
    add_playback_controls,
    add_robot_controls,
    drain,
    enqueue,
    follow_camera,
    overview_camera,
)
from locomotion.viewer.scene import RobotView, add_floor, base_body, floor_is_flat, robot_offsets, robot_size
from locomotion.viewer.server import start_server
from locomotion.viewer.tracking_plots import PLOT_EVERY, WINDOW_S, TrackingPlots

GAP = 1.0  # m between the ground that the robots of neighbouring files walk on


@dataclass(frozen=True)
class Seek:
    time_s: float


@dataclass(frozen=True)
class Loop:
    on: bool


class ReplayScene:
    """The robots of several rollouts, labelled, each file's beside the previous one's along y so that
    the ground they use over the whole recording never overlaps."""

    def __init__(self, scene: viser.SceneApi, rollouts: list[Rollout], labels: list[str]):
        self.rollouts = rollouts
        self.dt = min(r.policy_dt for r in rollouts)
        self.duration_s = max(r.num_steps * r.policy_dt for r in rollouts)
        self.views: list[RobotView] = []
        corners, flat_models, next_y = [], [], 0.0
        for k, (rollout, label) in enumerate(zip(rollouts, labels, strict=True)):
            model = compile_xml(rollout.scene_xml, rollout.terrain_heights)
            offsets = robot_offsets(model, rollout.num_robots)
            low, high = _footprint(rollout, model, offsets)
            shift = np.array([0.0, next_y - low[1], 0.0], np.float32)
            next_y += high[1] - low[1] + GAP
            self.views.append(
                RobotView(scene, f"/files/{k}/robots", model, rollout.foot_names, offsets + shift)
            )
            if floor_is_flat(model):
                flat_models.append(model)
            else:
                add_floor(scene, f"/files/{k}/floor", model, shift)
            middle = (low + high) / 2 + shift
            scene.add_label(
                f"/files/{k}/label",
                f"{label}  ({Path(rollout.checkpoint).name})",
                position=(middle[0], middle[1], 3.0 * self.views[-1].size),
                anchor="bottom-center",
            )
            corners += [low + shift, high + shift]
        if flat_models:  # one plane under every flat file
            add_floor(scene, "/floor", flat_models[0], np.zeros(3))
        self.camera = overview_camera(
            np.stack(corners), max(v.size for v in self.views)
        )  # (position, look_at)
        self.show(0.0)

    def step_of(self, rollout: Rollout, time_s: float) -> int:
        """The step of `rollout` shown at `time_s`: its last once it has ended."""
        return min(round(time_s / rollout.policy_dt), rollout.num_steps - 1)

    def show(self, time_s: float) -> None:
        for rollout, view in zip(self.rollouts, self.views, strict=True):
            view.show(rollout.frame(self.step_of(rollout, time_s)))


def _footprint(rollout: Rollout, model: mujoco.MjModel, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Low and high corners [3] (z = 0) of the ground a file needs: one robot size around every
    recorded base position, and its heightfield if it has one."""
    bases = (rollout.body_pos[:, :, base_body(model)] + offsets)[..., :2].reshape(-1, 2)  # [T·R, 2]
    margin = robot_size(model)
    points = [bases - margin, bases + margin]
    if not floor_is_flat(model):
        floor = model.geom(GROUND).id
        half = model.hfield_size[model.geom_dataid[floor]][:2]
        points += [model.geom_pos[floor][None, :2] - half, model.geom_pos[floor][None, :2] + half]
    xy = np.concatenate(points)
    return np.append(xy.min(0), 0.0), np.append(xy.max(0), 0.0)


class ReplayViewer:
    """Serves a `ReplayScene` with a timeline, robot selector and plots; `run()` plays it until a
    `Quit` request or Ctrl-C."""

    def __init__(self, rollouts: list[Rollout], labels: list[str], server: viser.ViserServer):
        self.requests: queue.Queue = queue.Queue()
        self._server = server
        self.scene = ReplayScene(server.scene, rollouts, labels)
        server.initial_camera.position, server.initial_camera.look_at = self.scene.camera
        # The robot selector's entries: (file, robot) pairs.
        self._robots = [(k, i) for k, r in enumerate(rollouts) for i in range(r.num_robots)]
        self._time_s, self._playing, self._speed, self._loop = 0.0, True, 1.0, True
        self._selected, self._follow, self._running = 0, False, True
        self._frames_drawn = 0

        gui = server.gui
        with gui.add_folder("Timeline"):
            step = self.scene.dt
            self._timeline = gui.add_slider(
                "Time (s)", min=0.0, max=self.scene.duration_s - step, step=step, initial_value=0.0
            )
            # The loop moves the slider too, as it plays; only the user's moves (from a client) seek.
            self._timeline.on_update(
                enqueue(self.requests, lambda event: Seek(self._timeline.value) if event.client else None)
            )
            add_playback_controls(gui, self.requests)
            loop = gui.add_checkbox("Loop", initial_value=True)
            loop.on_update(enqueue(self.requests, lambda _: Loop(loop.value)))
        with gui.add_folder("Robot"):
            names = [f"{labels[k]}: robot {i}" for k, i in self._robots]
            add_robot_controls(gui, self.requests, names, follow=False)
        with gui.add_folder("Plots"):
            # One set per list of reward terms: an ablated variant may lack some. The selected robot's shows.
            term_lists = dict.fromkeys(tuple(r.reward_names) for r in rollouts)  # each once, in file order
            self._plots = {names: TrackingPlots(gui, list(names)) for names in term_lists}

    def run(self) -> None:
        """The playback loop: apply requests, advance the clock while playing, draw."""
        ticker = Ticker()
        self._draw(replot=True)
        while self._running:
            requests = drain(self.requests)
            for request in requests:
                self._apply(request)
            if self._playing:
                self._advance()
            if self._playing or requests:
                self._draw(replot=bool(requests))
            ticker.wait(self.scene.dt / self._speed)

    def _apply(self, request: object) -> None:
        match request:
            case Seek(time_s):
                self._time_s = time_s
            case Play(playing):
                self._playing = playing
            case Speed(factor):
                self._speed = factor
            case Loop(on):
                self._loop = on
            case Select(robot):
                self._selected = robot
            case Follow(on):
                self._follow = on
            case Quit():
                self._running = False

    def _advance(self) -> None:
        """One frame on; at the end, back to the start when looping, else stay on the last frame."""
        self._time_s += self.scene.dt
        if self._time_s > self.scene.duration_s - self.scene.dt / 2:
            self._time_s = 0.0 if self._loop else self.scene.duration_s - self.scene.dt

    def _draw(self, replot: bool) -> None:
        """The scene at the clock's time; the plots too every PLOT_EVERY frames, or now if `replot`."""
        file, robot = self._robots[self._selected]
        with self._server.atomic():
            self.scene.show(self._time_s)
            self._timeline.value = self._time_s  # type: ignore[misc]  # viser's setter, unseen by mypy
            if self._follow:
                rollout = self.scene.rollouts[file]
                frame = rollout.frame(self.scene.step_of(rollout, self._time_s))
                follow_camera(self._server, self.scene.views[file].base_position(frame, robot))
        if replot or self._frames_drawn % PLOT_EVERY == 0:
            self._plot(file, robot)
        self._frames_drawn += 1

    def _plot(self, file: int, robot: int) -> None:
        """The selected robot's last WINDOW_S seconds up to the shown step."""
        rollout = self.scene.rollouts[file]
        end = self.scene.step_of(rollout, self._time_s) + 1
        steps = np.arange(max(0, end - round(WINDOW_S / rollout.policy_dt)), end)
        names = tuple(rollout.reward_names)
        for key, plots in self._plots.items():
            plots.visible = key == names
        self._plots[names].show(
            steps * rollout.policy_dt,
            rollout.commands[steps, robot],
            rollout.base_lin_vel[steps, robot],
            rollout.base_ang_vel[steps, robot],
            rollout.rewards[steps, robot],
        )


def write_html(rollouts: list[Rollout], labels: list[str], path: Path) -> None:
    """A self-contained page that replays `rollouts` side by side with viser's own player (no server).

    The page is viser's client with the recorded scene messages inlined: the scene, then each
    frame's poses, a policy step apart."""
    server = start_server("127.0.0.1", 0)  # the serializer records what it would send; no one connects
    try:
        scene = ReplayScene(server.scene, rollouts, labels)
        server.initial_camera.position, server.initial_camera.look_at = scene.camera
        serializer = server.get_scene_serializer()
        for step in range(round(scene.duration_s / scene.dt)):
            with server.atomic():
                scene.show(step * scene.dt)
            serializer.insert_sleep(scene.dt)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(serializer.as_html())
    finally:
        server.stop()
