"""What the figures and the animation both draw: mode colours, obstacles, range disks."""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Circle

from ..model.modes import Mode
from ..sim.result import SimResult

__all__ = ["MODE_COLORS", "NAMED_ROBOTS", "draw_obstacles", "obstacles"]

#: Figures name the robots of teams of at most this many robots (a crowd is unnamed).
NAMED_ROBOTS = 30


MODE_COLORS = {Mode.SAFE: "#2ca02c", Mode.CRITICAL: "#ff7f0e", Mode.UNSAFE: "#d62728"}


def edge_radii(result: SimResult) -> dict[int, float]:
    """Sensing radius drawn around each robot that keeps a range constraint."""
    out: dict[int, float] = {}
    cons = result.meta.get("scenario", {}).get("constraints", [])
    for c, tgt in zip(cons, result.target):
        if c.get("type") == "RangeConstraint" and "radius" in c:
            out[int(tgt)] = max(out.get(int(tgt), 0.0), float(c["radius"]))
    return out


def obstacles(scen: dict[str, Any]) -> list[tuple[tuple[float, float], float, float | None]]:
    """``(center, radius, critical_radius)`` [m] of every obstacle of a scenario.

    ``scen`` is :meth:`Scenario.to_dict` (a run's ``meta["scenario"]``): the world's
    obstacles (``Scenario(world=...)``, no critical radius) and those of
    :class:`~qpformation.ObstacleConstraint` edges (with theirs), each disk once.
    """
    found: dict[tuple[float, float, float], float | None] = {}
    for c, r in (scen.get("world") or {}).get("obstacles", []):
        found.setdefault((float(c[0]), float(c[1]), float(r)), None)
    for c in scen.get("constraints", []):
        if c.get("type") == "ObstacleConstraint":
            key = (float(c["center"][0]), float(c["center"][1]), float(c["radius"]))
            rc = float(c["critical_radius"])
            found[key] = max(rc, found.get(key) or rc)
    return [((x, y), r, rc) for (x, y, r), rc in found.items()]


def draw_obstacles(ax: Axes, result: SimResult | dict[str, Any]) -> None:
    """Obstacles as grey disks, their critical radius dotted; the world's bounds a line.

    ``result``: a run, or a scenario's :meth:`~qpformation.Scenario.to_dict`.
    """
    scen = result if isinstance(result, dict) else result.meta.get("scenario", {})
    for c, r, rc in obstacles(scen):
        ax.add_patch(Circle(c, r, color="0.55", zorder=0))
        if rc is not None:
            ax.add_patch(Circle(c, rc, fill=False, ls=":", lw=0.8, color="0.45", zorder=0))
    world = scen.get("world")
    if world:
        (c, r) = world["bounds"]
        ax.add_patch(Circle(tuple(c), r, fill=False, lw=1.2, color="0.3", zorder=0))


def team_extent(result: SimResult, radii: dict[int, float]) -> tuple[Any, Any]:
    """Lower-left and upper-right corners [m] that hold the whole run, goal and circles."""
    pad = max(radii.values(), default=0.5)
    pos = result.positions
    goals = result.goal.reshape(-1, 2)                       # one per team
    lo = np.minimum(pos.min(axis=(0, 1)), goals.min(axis=0)) - pad
    hi = np.maximum(pos.max(axis=(0, 1)), goals.max(axis=0)) + pad
    for c, r, rc in obstacles(result.meta.get("scenario", {})):   # near the run, whole
        near = np.all((np.asarray(c) + r + 0.5 > lo) & (np.asarray(c) - r - 0.5 < hi))
        if near:
            lo = np.minimum(lo, np.asarray(c) - (rc or r))
            hi = np.maximum(hi, np.asarray(c) + (rc or r))
    return lo, hi
