"""The viewer's live plots (viser uPlot) of one robot over a window of steps: commanded vs actual
velocity, and each reward term."""

from __future__ import annotations

import colorsys

import numpy as np
import viser
from viser import uplot

WINDOW_S = 5.0  # seconds of history the plots show
PLOT_EVERY = 5  # frames between plot updates: 10 Hz is smooth enough, and spares the websocket
_SECONDS: dict[str, uplot.Scale] = {"x": {"time": False}}  # uPlot reads x as dates unless told
_VELOCITIES = (("vx", "m/s"), ("vy", "m/s"), ("yaw rate", "rad/s"))


class TrackingPlots:
    """Three plots of commanded vs actual (vx, vy, yaw rate) and one of the weighted reward terms."""

    def __init__(self, gui: viser.GuiApi, reward_names: list[str]):
        empty = np.zeros(1)
        self._velocity = [
            gui.add_uplot(
                data=(empty, empty, empty),
                series=(
                    {"label": "t (s)"},
                    {"label": f"commanded {unit}", "stroke": "#888888", "width": 2},
                    {"label": f"actual {unit}", "stroke": "#d9480f", "width": 2},
                ),
                title=name,
                scales=_SECONDS,
                aspect=2.0,
            )
            for name, unit in _VELOCITIES
        ]
        self._rewards = gui.add_uplot(
            data=(empty, *[empty] * len(reward_names)),
            series=(
                {"label": "t (s)"},
                *(
                    uplot.Series(label=name, stroke=_colour(i, len(reward_names)), width=1.5)
                    for i, name in enumerate(reward_names)
                ),
            ),
            title="reward terms (weighted, per step)",
            scales=_SECONDS,
            aspect=1.2,
        )

    @property
    def visible(self) -> bool:
        return self._rewards.visible

    @visible.setter
    def visible(self, visible: bool) -> None:
        for plot in (*self._velocity, self._rewards):
            plot.visible = visible

    def show(
        self,
        times: np.ndarray,
        commands: np.ndarray,
        lin_vel: np.ndarray,
        ang_vel: np.ndarray,
        rewards: np.ndarray,
    ) -> None:
        """Plot `times` [W] s against commands [W, 3], base velocities [W, 3] and rewards [W, K]."""
        actual = np.concatenate([lin_vel[:, :2], ang_vel[:, 2:]], axis=1)  # what the command asks for
        for i, plot in enumerate(self._velocity):
            plot.data = (times, commands[:, i], actual[:, i])
        self._rewards.data = (times, *rewards.T)


def _colour(i: int, count: int) -> str:
    """The i-th of `count` evenly spaced hues, as #rrggbb."""
    r, g, b = colorsys.hsv_to_rgb(i / max(count, 1), 0.75, 0.85)
    return f"#{int(255 * r):02x}{int(255 * g):02x}{int(255 * b):02x}"
