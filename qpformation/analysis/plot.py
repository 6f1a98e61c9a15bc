"""Figures of the paper and of runs (matplotlib).

- :func:`coordinates`: a coordinate of every robot against time, faults shaded (Fig. 7).
- :func:`snapshots`: the team at chosen times, sensing circles dashed, goal as a star (Fig. 6).
- :func:`mode_timeline`: each robot's mode over time.
- :func:`constraint_values`: each constraint's ``g(t)`` with its ``δ`` and 0 lines.
- :func:`graphs`: ``G_f``, ``G_c`` and ``H`` drawn as in Figs. 1 and 3.
- :func:`alpha_bound`: α of CRITICAL robots against the eq. 6 bound.
- :func:`animate`: the run as an animation (``.save("run.gif")``, or ``"run.mp4"``
  with the ``video`` extra).
- :func:`compare_coordinates`, :func:`compare_constraints`, :func:`compare_modes`: the
  same figures for several runs side by side (one panel per controller);
  :func:`metric_distributions`: a sweep's metrics per controller (box plots).

Every function returns the matplotlib ``Figure`` (and draws into ``ax`` when given).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import matplotlib.pyplot as plt
import networkx as nx
import numpy as np
from matplotlib.axes import Axes
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from ..errors import InvalidInputError
from ..model.graphs import ConstraintGraph, FormationGraph, formation_graph_h
from ..model.modes import Mode
from ..sim.result import SimResult
from .animation import TeamAnimation, animate, check_video_path
from .drawing import MODE_COLORS, NAMED_ROBOTS, draw_obstacles, edge_radii, team_extent
from .metrics import alpha_bounds

__all__ = [
    "MODE_COLORS", "TeamAnimation", "alpha_bound", "animate", "check_video_path",
    "compare_constraints", "compare_coordinates", "compare_modes", "constraint_values",
    "coordinates", "graphs", "metric_distributions", "mode_timeline", "snapshots",
]

_EDGE_STYLE = {"formation": "-", "both": "-", "constraint": ":"}
#: The marker of each robot model in snapshots (a mixed team's models tell apart).
_MARKERS = {"SingleIntegrator": "o", "Unicycle": "s", "CarLike": "D"}
_POINTS = ("SingleIntegrator",)

"""Colour of each mode in every figure."""


def _axes(ax: Axes | None, figsize: tuple[float, float]) -> tuple[Figure, Axes]:
    if ax is None:
        fig, ax = plt.subplots(figsize=figsize, layout="constrained")
        return fig, ax
    return ax.figure, ax  # type: ignore[return-value]


def _finish_time_axes(ax: Axes, ylabel: str, title: str, legend: str = "x-small") -> None:
    """Time on x, ``ylabel`` on y, a title, a legend and a light grid."""
    ax.set_xlabel("t [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    if ax.get_legend_handles_labels()[0]:          # a legend only of what is labelled
        ax.legend(loc="best", fontsize=legend)
    ax.grid(alpha=0.3)


def _shade_faults(ax: Axes, result: SimResult) -> None:
    t_end = float(result.t[-1])
    for k, f in enumerate(result.faults):
        start = float(f["start"])
        end = t_end if f.get("duration") is None else min(start + float(f["duration"]), t_end)
        ax.axvspan(start, end, color="0.85", zorder=0,
                   label=f"{f['type']} {f['robot']}" if k < 4 else None)


def coordinates(result: SimResult, axis: str = "y", ax: Axes | None = None,
                title: str | None = None) -> Figure:
    """Each robot's ``axis`` coordinate [m] against time [s], fault intervals shaded (Fig. 7).

    Parameters
    ----------
    result : SimResult
    axis : {"x", "y"}
    ax : matplotlib Axes, optional
    title : str, optional

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> fig = qf.plot.coordinates(result, axis="y")
    >>> type(fig).__name__
    'Figure'
    """
    if axis not in ("x", "y"):
        raise InvalidInputError(f"coordinates: axis must be 'x' or 'y', got {axis!r}")
    col = 0 if axis == "x" else 1
    fig, ax = _axes(ax, (6.0, 3.6))
    _shade_faults(ax, result)
    for k, r in enumerate(result.robots):
        ax.plot(result.t, result.positions[:, k, col], label=r)
    _finish_time_axes(ax, f"{axis} [m]", title if title is not None
                      else f"{axis} coordinate — {result.controller}", legend="small")
    return fig




def _draw_team(ax: Axes, result: SimResult, k: int, radii: dict[int, float],
               trail: bool = True) -> None:
    q = result.positions[k]
    draw_obstacles(ax, result)
    if trail:
        for i in range(len(result.robots)):
            ax.plot(result.positions[: k + 1, i, 0], result.positions[: k + 1, i, 1],
                    color="0.7", lw=0.8, zorder=1)
    for i, rad in radii.items():
        ax.add_patch(Circle(tuple(q[i]), rad, fill=False, ls="--", lw=0.8, color="0.4"))
    colors = np.array([MODE_COLORS[Mode(int(m))] for m in result.modes[k]], dtype=object)
    models = result.models
    kinds = list(dict.fromkeys(models))
    for kind in kinds:
        sel = np.array([m == kind for m in models])
        ax.scatter(q[sel, 0], q[sel, 1], c=list(colors[sel]), s=40, zorder=3, edgecolors="k",
                   linewidths=0.5, marker=_MARKERS.get(kind, "o"),
                   label=kind if len(kinds) > 1 else None)
    if len(kinds) > 1:
        ax.legend(fontsize=6, loc="best", markerscale=0.8)
    head = result.headings
    if head is not None:
        turns = np.array([m not in _POINTS for m in models])   # a point robot has none
        h = head[k]
        ax.quiver(q[turns, 0], q[turns, 1], np.cos(h[turns]), np.sin(h[turns]), angles="xy",
                  scale_units="xy", scale=2.5, width=0.012, color="k", zorder=4)
    if len(result.robots) <= NAMED_ROBOTS:
        for i, r in enumerate(result.robots):
            ax.annotate(r, tuple(q[i]), textcoords="offset points", xytext=(5, 4), fontsize=8)
    g = result.goal.reshape(-1, 2)                           # one goal per team
    ax.plot(g[:, 0], g[:, 1], marker="*", ms=14 if len(g) == 1 else 6, color="gold", mec="k",
            zorder=2, ls="none")


def snapshots(result: SimResult, times: Sequence[float] = (0.0,), ncols: int | None = None,
              trail: bool = True, label: str | None = None) -> Figure:
    """The team at the samples nearest ``times`` [s] (Fig. 6).

    Robots are coloured by mode (:data:`MODE_COLORS`), with a heading arrow for models
    that have one (in a mixed team, the marker tells the model: a circle for a point
    robot, a square for a unicycle, a diamond for a car); the dashed circles are the
    sensing radii of range constraints
    around the robots that keep them; the goal is the star. Obstacles (of the world
    and of obstacle constraints) are grey disks, their critical radius dotted, and
    the world's bounds a solid circle. ``label`` names the run
    in the title (default: the controller's name).

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> fig = qf.plot.snapshots(result, times=(0.0, 1.0))
    >>> type(fig).__name__
    'Figure'
    """
    times = list(times)
    if not times:
        raise InvalidInputError("snapshots: times must not be empty")
    ncols = ncols or min(len(times), 4)
    nrows = math.ceil(len(times) / ncols)
    radii = edge_radii(result)
    lo, hi = team_extent(result, radii)
    aspect = float(np.clip((hi[0] - lo[0]) / (hi[1] - lo[1]), 0.4, 2.5))
    fig, axes = plt.subplots(nrows, ncols, figsize=(0.6 + 3.0 * aspect * ncols, 3.4 * nrows),
                             squeeze=False, layout="constrained")
    for j, t in enumerate(times):
        ax = axes[j // ncols][j % ncols]
        k = int(np.argmin(np.abs(result.t - t)))
        _draw_team(ax, result, k, radii, trail=trail)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.set_title(f"t = {result.t[k]:.1f} s", fontsize=9)
        ax.tick_params(labelsize=7)
    for j in range(len(times), nrows * ncols):
        axes[j // ncols][j % ncols].set_visible(False)
    fig.suptitle(f"snapshots — {label or result.controller}", fontsize=10)
    return fig


def mode_timeline(result: SimResult, ax: Axes | None = None, label: str | None = None
                  ) -> Figure:
    """Each robot's mode (SAFE, CRITICAL, UNSAFE) against time [s].

    ``label`` names the run in the title (default: the controller's name).

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> fig = qf.plot.mode_timeline(result)
    >>> type(fig).__name__
    'Figure'
    """
    n = len(result.robots)
    fig, ax = _axes(ax, (6.0, 0.5 + 0.35 * n))
    cmap = ListedColormap([MODE_COLORS[m] for m in Mode])
    ax.imshow(result.modes.T, aspect="auto", cmap=cmap, vmin=0, vmax=2, interpolation="nearest",
              extent=(float(result.t[0]), float(result.t[-1]), n - 0.5, -0.5))
    ax.set_yticks(range(n), result.robots)
    ax.set_xlabel("t [s]")
    handles = [plt.Rectangle((0, 0), 1, 1, color=MODE_COLORS[m]) for m in Mode]
    ax.legend(handles, [m.name for m in Mode], loc="upper right", fontsize="x-small", ncols=3)
    ax.set_title(f"modes — {label or result.controller}")
    return fig


def constraint_values(result: SimResult, ax: Axes | None = None, label: str | None = None
                      ) -> Figure:
    """Each constraint's ``g(t)`` with its threshold ``δ`` (dotted) and 0 (solid red).

    ``label`` names the run in the title (default: the controller's name).

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> fig = qf.plot.constraint_values(result)
    >>> type(fig).__name__
    'Figure'
    """
    fig, ax = _axes(ax, (6.0, 3.4))
    _shade_faults(ax, result)
    for e, lab in enumerate(result.constraint_labels):
        line, = ax.plot(result.t, result.constraint_values[:, e], label=f"g[{lab}]")
        ax.axhline(result.delta[e], color=line.get_color(), ls=":", lw=1)
    ax.axhline(0.0, color="#d62728", lw=1)
    _finish_time_axes(ax, "g", f"constraints (δ dotted, 0 red) — {label or result.controller}")
    return fig


def graphs(formation: FormationGraph, constraints: ConstraintGraph,
           g: Sequence[float] | None = None, positions: dict[str, Any] | None = None
           ) -> Figure:
    """``G_f``, ``G_c`` and (when ``g`` is given) ``H``, as in Figs. 1 and 3.

    Parameters
    ----------
    formation, constraints : FormationGraph, ConstraintGraph
    g : sequence of float, optional
        Constraint values (constraint order) for the formation graph ``H``; solid
        arrows are control edges kept, dotted ones active constraints.
    positions : mapping of robot to (x, y), optional
        Where to draw the nodes (default: the formation's set-points).

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> fig = qf.plot.graphs(scenario.formation, scenario.constraints)
    >>> type(fig).__name__
    'Figure'
    """
    pos = {r: tuple(p) for r, p in (positions or formation.setpoints((0.0, 0.0))).items()}
    panels: list[tuple[str, nx.DiGraph, str]] = [
        ("G_f (formation control graph)", formation.to_networkx(), "-"),
        ("G_c (constraint graph)", constraints.to_networkx(), ":")]
    if g is not None:
        panels.append(("H (formation graph)", formation_graph_h(formation, constraints, g), ""))
    fig, axes = plt.subplots(1, len(panels), figsize=(3.6 * len(panels), 3.4),
                             layout="constrained")
    for ax, (title, G, style) in zip(np.atleast_1d(axes), panels):
        G.add_nodes_from(formation.robots)
        nx.draw_networkx_nodes(G, pos, ax=ax, node_color="white", edgecolors="k", node_size=500)
        nx.draw_networkx_labels(G, pos, ax=ax, font_size=9)
        for ls in ("-", ":"):
            edges = [(a, b) for a, b, d in G.edges(data=True)
                     if (style or _EDGE_STYLE[d.get("kind", "formation")]) == ls]
            nx.draw_networkx_edges(G, pos, edgelist=edges, ax=ax, style=ls, arrows=True,
                                   arrowsize=14, node_size=500,
                                   connectionstyle="arc3,rad=0.12")
        ax.set_title(title, fontsize=9)
        ax.set_axis_off()
    return fig


def alpha_bound(result: SimResult, scenario: Any, ax: Axes | None = None,
                cap: float = 5.0) -> Figure:
    """α of each CRITICAL robot against the eq. 6 bound along the run.

    Dots are the run's ``alpha`` (the closed-form law's α, or the QP filter's
    ``α* = λ/k``); lines are the bound ``‖∇φ‖²/|∇φ·∇g*|`` of eq. 6
    (:func:`qpformation.metrics.alpha_bounds`), drawn at ``cap`` where it is infinite
    or larger.

    Parameters
    ----------
    result : SimResult
    scenario : Scenario
        The scenario of the run (for the constraints' gradients).
    ax : matplotlib Axes, optional
    cap : float
        Upper limit of the drawn bound [dimensionless].

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> fig = qf.plot.alpha_bound(result, scenario)
    >>> type(fig).__name__
    'Figure'
    """
    bounds = alpha_bounds(result, scenario)
    fig, ax = _axes(ax, (6.5, 3.2))
    for i, r in enumerate(result.robots):
        crit = result.modes[:, i] == Mode.CRITICAL
        if not crit.any():
            continue
        line, = ax.plot(result.t[crit], result.alpha[crit, i], ".", ms=3, label=f"α {r}")
        ax.plot(result.t, np.minimum(bounds[:, i], cap), "-", lw=0.8, color=line.get_color(),
                label=f"eq. 6 bound {r}")
    _finish_time_axes(ax, "α", f"α against the eq. 6 bound — {result.controller}")
    return fig




# --------------------------------------------------------------------------- comparisons
# Figures of several runs side by side (the experiment runner's figures).

def _check_results(results: Mapping[str, SimResult], what: str) -> list[tuple[str, SimResult]]:
    if not isinstance(results, Mapping) or not results:
        raise InvalidInputError(f"{what}: results must be a non-empty mapping of label to "
                                "SimResult")
    for label, res in results.items():
        if not isinstance(res, SimResult):
            raise InvalidInputError(f"{what}: results[{label!r}] is not a SimResult, got "
                                    f"{type(res).__name__}")
    return list(results.items())


def compare_coordinates(results: Mapping[str, SimResult], axis: str = "y",
                        ncols: int | None = None) -> Figure:
    """Fig. 7 for several runs side by side, one panel per run (same y scale).

    Each panel is :func:`coordinates`: each robot's ``axis`` coordinate [m] against
    time [s], fault intervals shaded.

    Parameters
    ----------
    results : mapping of label to SimResult
        The runs, e.g. one per controller.
    axis : {"x", "y"}
    ncols : int, optional
        Panels per row (default: all in one row, at most 3).

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> fig = qf.plot.compare_coordinates({"a": result, "b": result})
    >>> type(fig).__name__
    'Figure'
    """
    items = _check_results(results, "compare_coordinates")

    def draw(ax: Axes, label: str, res: SimResult) -> None:
        coordinates(res, axis=axis, ax=ax, title=label)

    return _panels(items, ncols, 3.2, draw)


def _panels(items: list[tuple[str, SimResult]], ncols: int | None, height: float,
            draw: Any) -> Figure:
    """One panel per run on a grid with a shared y axis, ``draw(ax, label, result)`` each."""
    ncols = ncols or min(len(items), 3)
    nrows = math.ceil(len(items) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.4 * ncols, height * nrows), squeeze=False,
                             sharey=True, layout="constrained")
    for j, (label, res) in enumerate(items):
        draw(axes[j // ncols][j % ncols], label, res)
    for j in range(len(items), nrows * ncols):
        axes[j // ncols][j % ncols].set_visible(False)
    return fig


def compare_constraints(results: Mapping[str, SimResult], ncols: int | None = None) -> Figure:
    """Each constraint's ``g(t)`` with its ``δ`` and 0 lines, one panel per run (same scale).

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> fig = qf.plot.compare_constraints({"a": result, "b": result})
    >>> type(fig).__name__
    'Figure'
    """
    items = _check_results(results, "compare_constraints")

    def draw(ax: Axes, label: str, res: SimResult) -> None:
        constraint_values(res, ax=ax)
        ax.set_title(label)

    return _panels(items, ncols, 3.0, draw)


def compare_modes(results: Mapping[str, SimResult]) -> Figure:
    """Each robot's mode timeline, one panel per run, stacked on a shared time axis.

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> fig = qf.plot.compare_modes({"a": result, "b": result})
    >>> type(fig).__name__
    'Figure'
    """
    items = _check_results(results, "compare_modes")
    n = max(len(res.robots) for _, res in items)
    fig, axes = plt.subplots(len(items), 1, figsize=(7.0, len(items) * (0.6 + 0.3 * n)),
                             squeeze=False, sharex=True, layout="constrained")
    for j, (label, res) in enumerate(items):
        ax = axes[j][0]
        mode_timeline(res, ax=ax)
        ax.set_title(label, fontsize=9)
        if j < len(items) - 1:
            ax.set_xlabel("")
    return fig


def metric_distributions(runs: Any, metrics: Sequence[str],
                         controllers: Sequence[str] | None = None, ncols: int = 4) -> Figure:
    """The distribution of each metric per controller over a sweep's runs (box plots).

    Parameters
    ----------
    runs : DataFrame
        Rows of ``runs.csv`` (columns ``controller`` and the metrics).
    metrics : sequence of str
        The metric columns to draw, one panel each.
    controllers : sequence of str, optional
        Controller labels in drawing order (default: order of appearance).
    ncols : int
        Panels per row.

    Examples
    --------
    >>> import pandas as pd
    >>> import qpformation as qf
    >>> runs = pd.DataFrame({"controller": ["a", "a", "b", "b"], "max_g": [-0.3, -0.1, -0.2, 0.0]})
    >>> fig = qf.plot.metric_distributions(runs, ["max_g"])
    >>> type(fig).__name__
    'Figure'
    """
    if "controller" not in getattr(runs, "columns", ()):
        raise InvalidInputError("metric_distributions: runs must be a DataFrame with a "
                                "'controller' column")
    metrics = list(metrics)
    for m in metrics:
        if m not in runs.columns:
            raise InvalidInputError(f"metric_distributions: no column {m!r} in runs")
    if not metrics:
        raise InvalidInputError("metric_distributions: metrics must not be empty")
    labels = list(controllers) if controllers is not None else list(
        dict.fromkeys(runs["controller"]))
    ncols = min(ncols, len(metrics))
    nrows = math.ceil(len(metrics) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.3 * ncols, 2.8 * nrows), squeeze=False,
                             layout="constrained")
    for j, m in enumerate(metrics):
        ax = axes[j // ncols][j % ncols]
        data = []
        for c in labels:
            vals = np.asarray(runs.loc[runs["controller"] == c, m], dtype=float)
            data.append(vals[np.isfinite(vals)])
        ax.boxplot(data, showfliers=True, flierprops={"markersize": 2})
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right",
                      fontsize=7)
        ax.set_title(m, fontsize=9)
        ax.tick_params(axis="y", labelsize=7)
        ax.grid(alpha=0.3, axis="y")
    for j in range(len(metrics), nrows * ncols):
        axes[j // ncols][j % ncols].set_visible(False)
    return fig
