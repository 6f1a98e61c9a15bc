"""The figures of a comparison and of one run, written atomically as PNG files.

Every title names the run by its label in the experiment (``qp-exact+estimate``),
the name its caption and tables use, not by the controller's class name.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import pandas as pd

from .._io import atomic_write
from ..analysis import plot
from ..sim.result import SimResult
from .summary import HEADLINE_METRICS

__all__ = ["CROWD_FIGURES", "FIGURE_DPI", "comparison_figures", "run_figures", "safe_name",
           "save_figure", "snapshot_times", "worst_run_figure"]

FIGURE_DPI = 110
"""Resolution of every PNG written [dots per inch]."""

#: Above this many robots a run is a crowd: its figures are the snapshots alone (a curve
#: per robot of Fig. 7, of the modes and of g(t) is noise, and takes minutes to draw).
CROWD_FIGURES = 100


@functools.lru_cache(maxsize=1024)
def safe_name(label: str) -> str:
    """``label`` as a file-name part (anything but ``A-Za-z0-9_.+-`` becomes ``_``)."""
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", label)


def save_figure(fig: Any, path: Path) -> Path:
    """Write ``fig`` as a PNG to ``path`` atomically, close it and return the path."""
    atomic_write(path, lambda fh: fig.savefig(fh, dpi=FIGURE_DPI, format="png"), "wb")
    plt.close(fig)
    return path


def snapshot_times(result: SimResult) -> tuple[float, ...]:
    """Up to six times [s] to draw the team at: start, end, and each fault's start and end."""
    end = float(result.t[-1])
    times = {0.0, end}
    for f in result.faults:
        start = float(f["start"])
        dur = f.get("duration")
        if start < end:
            times.add(round(start, 6))
            if dur is not None and start + dur < end:
                times.add(round(start + dur, 6))
    ts = sorted(times)
    if len(ts) < 4:
        ts = sorted(set(ts) | {round(end / 3, 6), round(2 * end / 3, 6)})
    return tuple(ts[:6])


def run_figures(result: SimResult, out: Path, label: str, prefix: str = ""
                ) -> list[tuple[str, Path]]:
    """Fig. 7, Fig. 6, the mode timeline and g(t) of one run; ``(caption, path)`` pairs.

    Parameters
    ----------
    result : SimResult
    out : Path
        Folder to write into.
    label : str
        The run's label (titles and captions).
    prefix : str
        Prefix of the file names.
    """
    if len(result.robots) > CROWD_FIGURES:
        return [(f"Fig. 6: snapshots of the crowd, {label}.", save_figure(
            plot.snapshots(result, times=snapshot_times(result), label=label),
            out / f"{prefix}fig6_snapshots.png"))]
    figs = [
        ("fig7_y.png", plot.coordinates(result, axis="y", title=f"y coordinate — {label}"),
         f"Fig. 7: each robot's y coordinate against time, {label} (faults shaded)."),
        ("fig6_snapshots.png", plot.snapshots(result, times=snapshot_times(result), label=label),
         f"Fig. 6: snapshots of the team, {label}."),
        ("modes.png", plot.mode_timeline(result, label=label),
         f"Each robot's mode against time, {label}."),
        ("constraints.png", plot.constraint_values(result, label=label),
         f"Each constraint's g(t), {label}, with its δ (critical) and 0 (unsafe) lines."),
    ]
    return [(caption, save_figure(fig, out / f"{prefix}{name}")) for name, fig, caption in figs]


def comparison_figures(results: Mapping[str, SimResult], out: Path, runs: pd.DataFrame,
                       labels: Sequence[str], sweep: bool) -> list[tuple[str, Path]]:
    """The figures of a comparison; ``(caption, path)`` pairs.

    A sweep gets the distribution of each headline metric per controller; a
    single-instance experiment gets Fig. 7, g(t) and the modes side by side, and
    Fig. 6 per controller.

    Parameters
    ----------
    results : mapping of str to SimResult
        The runs' trajectories by label (single-instance experiments).
    out : Path
        Folder to write into.
    runs : DataFrame
        Rows of ``runs.csv``.
    labels : sequence of str
        Controller labels in order.
    sweep : bool
        Whether the experiment is a sweep.
    """
    written: list[tuple[str, Path]] = []

    def save(fig: Any, name: str, caption: str) -> None:
        written.append((caption, save_figure(fig, out / name)))

    if sweep:
        ok = runs[runs["status"] == "ok"]
        if len(ok):
            fig = plot.metric_distributions(ok, [m for m in HEADLINE_METRICS if m in ok],
                                            controllers=labels)
            save(fig, "distributions.png",
                 "Distribution of each headline metric per controller over the sweep's runs.")
        return written
    if not results:
        return written
    if max(len(r.robots) for r in results.values()) > CROWD_FIGURES:
        for label, res in results.items():          # a crowd: one curve per robot is noise
            save(plot.snapshots(res, times=snapshot_times(res), label=label),
                 f"fig6_snapshots_{safe_name(label)}.png",
                 f"Fig. 6: snapshots of the crowd, {label}.")
        return written
    save(plot.compare_coordinates(results, axis="y"), "fig7_y.png",
         "Fig. 7: each robot's y coordinate against time, per controller (faults shaded).")
    save(plot.compare_constraints(results), "constraints.png",
         "Each constraint's g(t) per controller, with its δ (critical) and 0 (unsafe) lines.")
    save(plot.compare_modes(results), "modes.png",
         "Each robot's mode (SAFE / CRITICAL / UNSAFE) against time, per controller.")
    for label, res in results.items():
        save(plot.snapshots(res, times=snapshot_times(res), label=label),
             f"fig6_snapshots_{safe_name(label)}.png",
             f"Fig. 6: snapshots of the team, {label}.")
    return written


def worst_run_figure(result: SimResult, out: Path, label: str, instance: int, command: str
                     ) -> tuple[str, Path]:
    """Fig. 6 of a sweep's worst run of ``label``: ``worst_LABEL.png`` and its caption.

    Parameters
    ----------
    result : SimResult
        The run, simulated again from its seed.
    out : Path
        Folder to write into.
    label : str
        Controller label.
    instance : int
        Its scenario instance.
    command : str
        The command that replays it (in the caption).
    """
    fig = plot.snapshots(result, times=snapshot_times(result),
                         label=f"{label}, instance {instance}")
    path = save_figure(fig, out / f"worst_{safe_name(label)}.png")
    return (f"Fig. 6 of the worst run of {label} (instance {instance}, largest max_g); "
            f"replay it alone: {command}", path)
