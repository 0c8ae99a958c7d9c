"""The live viewer: robots stepped by a `LiveSource`, drawn in the browser with controls and plots.

Threads: viser's GUI callbacks only put requests on `requests`. `run()` is the sim loop and the one
thread that calls the source; it applies the requests between steps.
"""

from __future__ import annotations

import queue
from collections import deque
from dataclasses import dataclass

import numpy as np
import viser

from locomotion.rollout import Frame
from locomotion.sim.scene import compile_xml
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
    place_camera,
)
from locomotion.viewer.protocol import LiveSource
from locomotion.viewer.scene import RobotView, add_floor, robot_offsets
from locomotion.viewer.tracking_plots import PLOT_EVERY, WINDOW_S, TrackingPlots


@dataclass(frozen=True)
class StepOnce:
    """Advance one step, also while paused."""


@dataclass(frozen=True)
class Reset:
    """New episodes for every robot."""


@dataclass(frozen=True)
class Connected:
    """A browser connected: its camera starts at the selected robot, even while paused."""

    client: viser.ClientHandle


@dataclass(frozen=True)
class Command:
    value: tuple[float, ...] | None  # (vx, vy, yaw rate) of the selected robot; None: the task's


class LiveViewer:
    """Serves `source`'s robots on `server`; `run()` steps them until a `Quit` request or Ctrl-C."""

    def __init__(self, source: LiveSource, server: viser.ViserServer):
        self.requests: queue.Queue = queue.Queue()
        self._source = source
        self._server = server
        model = compile_xml(source.scene_xml, source.terrain_heights)
        offsets = robot_offsets(model, source.num_robots)
        add_floor(server.scene, "/floor", model, np.zeros(3))
        self._robots = RobotView(server.scene, "/robots", model, source.foot_names, offsets)

        self._frame = source.frame()
        self._history: deque[tuple[int, Frame]] = deque(maxlen=round(WINDOW_S / source.policy_dt))
        self._steps = 0
        self._playing, self._speed, self._running = True, 1.0, True
        self._selected, self._follow = 0, True
        self._command: tuple[float, ...] | None = None  # the selected robot's override
        self._pending_steps = 0
        self._changed = True  # something to draw
        self._replot = True  # the plots show another robot or episode than they did

        position, look_at = overview_camera(
            self._robots.base_position(self._frame, 0)[None], self._robots.size
        )
        server.initial_camera.position, server.initial_camera.look_at = position, look_at
        self._camera_offset = position - look_at  # where a new browser's camera starts, from the robot
        self._add_gui(server.gui, source)
        server.on_client_connect(lambda client: self.requests.put(Connected(client)))

    def _add_gui(self, gui: viser.GuiApi, source: LiveSource) -> None:
        requests = self.requests
        with gui.add_folder("Playback"):
            add_playback_controls(gui, requests)
            gui.add_button("Step").on_click(enqueue(requests, lambda _: StepOnce()))
            gui.add_button("Reset").on_click(enqueue(requests, lambda _: Reset()))
        with gui.add_folder("Robot"):
            labels = [f"robot {i}" for i in range(source.num_robots)]
            add_robot_controls(gui, requests, labels, follow=True)
            override = gui.add_checkbox("Override command", initial_value=False)
            names = ("vx (m/s)", "vy (m/s)", "yaw rate (rad/s)")
            sliders = [
                gui.add_slider(name, min=float(low), max=float(high), step=0.05, initial_value=0.0)
                for name, (low, high) in zip(names, source.command_ranges, strict=True)
            ]

            def command_request(event: viser.GuiEvent) -> Command | None:
                if override.value:
                    return Command(tuple(s.value for s in sliders))
                if event.target is override:  # just switched off: back to the task's commands
                    return Command(None)
                return None  # a slider moved, but the task's commands rule

            on_change = enqueue(requests, command_request)
            override.on_update(on_change)
            for slider in sliders:
                slider.on_update(on_change)
        with gui.add_folder("Plots"):
            self._plots = TrackingPlots(gui, source.reward_names)

    def run(self) -> None:
        """The sim loop: apply requests, step unless paused, draw; at the policy rate × speed."""
        ticker = Ticker()
        while self._running:
            for request in drain(self.requests):
                self._apply(request)
            if self._playing or self._pending_steps:
                self._pending_steps = max(0, self._pending_steps - 1)
                self._step()
            if self._changed:
                self._draw()
            ticker.wait(self._source.policy_dt / self._speed)

    def _apply(self, request: object) -> None:
        source = self._source
        match request:
            case Play(playing):
                self._playing = playing
            case Speed(factor):
                self._speed = factor
            case StepOnce():
                self._pending_steps += 1
            case Reset():
                source.reset()
                self._frame = source.frame()
                self._history.clear()
                self._replot = True
            case Select(robot):
                if self._command is not None:  # the override moves to the newly selected robot
                    source.release_command(self._selected)
                    source.hold_command(robot, np.asarray(self._command))
                self._selected = robot
                self._replot = True
            case Follow(on):
                self._follow = on
            case Command(None):
                source.release_command(self._selected)
                self._command = None
            case Command(value):
                source.hold_command(self._selected, np.asarray(value))
                self._command = value
            case Connected(client):
                target = self._robots.base_position(self._frame, self._selected)
                place_camera(client, target + self._camera_offset, target)
            case Quit():
                self._running = False
        self._changed = True

    def _step(self) -> None:
        self._source.step()
        self._frame = self._source.frame()
        self._steps += 1
        self._history.append((self._steps, self._frame))
        self._changed = True

    def _draw(self) -> None:
        with self._server.atomic():
            self._robots.show(self._frame)
            if self._follow:
                follow_camera(self._server, self._robots.base_position(self._frame, self._selected))
        if self._history and (self._replot or self._steps % PLOT_EVERY == 0):
            self._plot()
            self._replot = False
        self._changed = False

    def _plot(self) -> None:
        robot = self._selected
        steps, frames = zip(*self._history, strict=True)
        self._plots.show(
            np.array(steps) * self._source.policy_dt,
            np.stack([f.commands[robot] for f in frames]),
            np.stack([f.base_lin_vel[robot] for f in frames]),
            np.stack([f.base_ang_vel[robot] for f in frames]),
            np.stack([f.rewards[robot] for f in frames]),
        )
