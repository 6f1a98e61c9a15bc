"""The team at one instant as a picture: the frames the environments render.

:class:`TeamFrame` draws a scenario's team from arrays (positions, modes, constraint
values) into an RGB array with matplotlib's Agg canvas, without pyplot, so that
frames can be drawn anywhere; :class:`TeamWindow` shows such frames in a window
(``render_mode="human"``).
"""

from __future__ import annotations

from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import InvalidInputError
from ..model.modes import Mode
from ..model.scenario import Scenario
from .drawing import MODE_COLORS, draw_obstacles

__all__ = ["TeamFrame", "TeamWindow"]

FloatArray = NDArray[np.float64]

#: Colours of a constraint edge's segment: kept (``g ≤ δ``), critical, violated.
EDGE_COLORS = {"kept": "0.65", "critical": "#ff7f0e", "violated": "#d62728"}


class TeamFrame:
    """Pictures of one scenario's team, each an ``(height, width, 3)`` uint8 array.

    A frame shows the robots coloured by mode (:data:`~.drawing.MODE_COLORS`) and
    named, each constraint edge as a segment between its two robots (grey: ``g ≤ δ``;
    orange: critical, ``δ < g ≤ 0``; red: violated, ``g > 0``), the sensing radius of
    each range constraint dashed around its keeper, the obstacles and the goal (a
    star). The view holds the start, the goal and the robots, whole.

    Parameters
    ----------
    scenario : Scenario
    width, height : int
        Size of a frame [px].

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.analysis.frames import TeamFrame
    >>> scenario = qf.scenarios.paper_line()
    >>> frame = TeamFrame(scenario, width=240, height=240)
    >>> image = frame.draw(np.array(list(scenario.initial.values())), np.zeros(3, dtype=int),
    ...                    np.array([-1.0, -1.0]), t=0.0)
    >>> image.shape, image.dtype.name
    ((240, 240, 3), 'uint8')
    """

    def __init__(self, scenario: Scenario, width: int = 480, height: int = 480):
        if not isinstance(scenario, Scenario):
            raise InvalidInputError(f"TeamFrame takes a Scenario, got "
                                    f"{type(scenario).__name__}")
        for name, val in (("width", width), ("height", height)):
            if isinstance(val, bool) or not isinstance(val, (int, np.integer)) or val < 32:
                raise InvalidInputError(f"TeamFrame: {name} must be an integer >= 32 [px], "
                                        f"got {val!r}")
        self.scenario = scenario
        self.width, self.height = int(width), int(height)
        net = scenario.network
        self._scen = scenario.to_dict()
        self._goal = np.asarray(net.goal, dtype=float).reshape(-1, 2)
        self._start = scenario.initial_positions()
        radius = net.range_radius
        self._radii: dict[int, float] = {}
        for e in np.flatnonzero(np.isfinite(radius)):
            i = int(net.target[e])
            self._radii[i] = max(self._radii.get(i, 0.0), float(radius[e]))
        self._pad = max(self._radii.values(), default=0.5)
        dpi = 80
        self.figure = Figure(figsize=(self.width / dpi, self.height / dpi), dpi=dpi)
        self._canvas = FigureCanvasAgg(self.figure)
        self._ax = self.figure.add_axes((0.08, 0.06, 0.9, 0.86))

    def draw(self, positions: Any, modes: Any, constraint_values: Any, t: float,
             headings: Any = None) -> NDArray[np.uint8]:
        """The team at time ``t`` [s].

        Parameters
        ----------
        positions : array (n, 2)
            True reference-point positions [m].
        modes : array of int (n,)
            Each robot's :class:`~qpformation.Mode`.
        constraint_values : array (m,)
            True ``g`` of each constraint edge.
        t : float
            Time [s], in the title.
        headings : array (n,), optional
            Headings [rad] (models that have one): drawn as arrows.

        Returns
        -------
        ndarray of uint8 (height, width, 3)
        """
        net = self.scenario.network
        q = np.asarray(positions, dtype=float)
        g = np.asarray(constraint_values, dtype=float)
        ax = self._ax
        ax.clear()
        draw_obstacles(ax, self._scen)
        for e in range(net.m):
            s, k = int(net.source[e]), int(net.target[e])
            if s == k:
                continue
            kind = ("violated" if g[e] > 0 else "critical" if g[e] > net.delta[e]
                    else "kept")
            ax.plot(q[[s, k], 0], q[[s, k], 1], color=EDGE_COLORS[kind],
                    lw=2.2 if kind != "kept" else 1.0, zorder=1)
        for i, rad in self._radii.items():
            ax.add_patch(Circle(tuple(q[i]), rad, fill=False, ls="--", lw=0.7, color="0.5"))
        colors = [MODE_COLORS[Mode(int(m))] for m in modes]
        ax.scatter(q[:, 0], q[:, 1], c=colors, s=45, zorder=3, edgecolors="k",
                   linewidths=0.5)
        if headings is not None:
            h = np.asarray(headings, dtype=float)
            ax.quiver(q[:, 0], q[:, 1], np.cos(h), np.sin(h), angles="xy",
                      scale_units="xy", scale=2.5, width=0.012, color="k", zorder=4)
        for i, r in enumerate(net.robots):
            ax.annotate(r, tuple(q[i]), textcoords="offset points", xytext=(5, 4), fontsize=8)
        ax.plot(self._goal[:, 0], self._goal[:, 1], ls="", marker="*", ms=14, color="gold",
                mec="k", zorder=2)
        pts = np.concatenate([q, self._goal, self._start])
        lo, hi = pts.min(axis=0) - self._pad, pts.max(axis=0) + self._pad
        centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 1.0)
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
        ax.set_title(f"{self.scenario.name} — t = {t:.2f} s", fontsize=9)
        self._canvas.draw()
        return np.asarray(self._canvas.buffer_rgba())[:, :, :3].copy()

    def close(self) -> None:
        """Release the figure."""
        self.figure.clear()


class TeamWindow:
    """A window that shows frames as they come (``render_mode="human"``).

    With an interactive matplotlib backend each frame is shown for ``1 / fps``
    seconds; with a non-interactive one (Agg, a notebook's inline backend) frames are
    drawn into a figure that is never shown.

    Parameters
    ----------
    fps : float
        Frames per second [1/s].

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.analysis.frames import TeamFrame, TeamWindow
    >>> scenario = qf.scenarios.paper_line()
    >>> frame = TeamFrame(scenario, width=240, height=240)
    >>> image = frame.draw(np.array(list(scenario.initial.values())), np.zeros(3, dtype=int),
    ...                    np.array([-1.0, -1.0]), t=0.0)
    >>> window = TeamWindow(fps=20.0)
    >>> window.show(image) if hasattr(window, "show") else None
    >>> window.close()
    """

    def __init__(self, fps: float = 20.0):
        self.fps = v.real(fps, "TeamWindow: fps", positive=True)
        self._fig: Any = None
        self._image: Any = None

    def show(self, frame: NDArray[np.uint8]) -> None:
        """Show one frame (an ``(height, width, 3)`` uint8 array)."""
        if self._fig is None:
            self._fig = plt.figure(figsize=(frame.shape[1] / 80, frame.shape[0] / 80), dpi=80)
            ax = self._fig.add_axes((0, 0, 1, 1))
            ax.set_axis_off()
            self._image = ax.imshow(frame)
        else:
            self._image.set_data(frame)
        if type(self._fig.canvas) is not FigureCanvasAgg:     # an interactive backend
            self._fig.canvas.draw_idle()
            plt.pause(1.0 / self.fps)

    def close(self) -> None:
        """Close the window (if one is open)."""
        if self._fig is not None:
            plt.close(self._fig)
            self._fig = self._image = None
