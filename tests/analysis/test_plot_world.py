"""Obstacles in the figures: snapshots and animations draw them."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402
from support.worlds import corridor  # noqa: E402

import qpformation as qf  # noqa: E402
from qpformation.analysis import plot


def _filled(ax) -> list[tuple[tuple[float, float], float]]:
    return sorted((tuple(np.round(p.center, 6)), round(p.radius, 6)) for p in ax.patches
                  if isinstance(p, Circle) and p.get_fill())


def test_snapshots_and_animation_draw_every_obstacle_once(tmp_path) -> None:
    res = qf.simulate(corridor(duration=5.0), qf.ClosedFormSwitching(gain=1.0))
    want = [((-1.3, 3.0), 0.8), ((1.3, 3.0), 0.8)]
    fig = plot.snapshots(res, times=(0.0, 5.0))
    for ax in fig.axes[:2]:
        assert _filled(ax) == want
        lo, hi = ax.get_xlim(), ax.get_ylim()
        assert lo[0] <= -2.1 and lo[1] >= 2.1 and hi[1] >= 4.1     # the disks are in view
    anim = plot.animate(res, every=50)
    assert _filled(anim._fig.axes[0]) == want
    anim.save(str(tmp_path / "run.gif"))


def test_a_run_without_obstacles_draws_none() -> None:
    res = qf.simulate(qf.scenarios.paper_line().replace(duration=2.0),
                      qf.ClosedFormSwitching(gain=1.0))
    assert _filled(plot.snapshots(res).axes[0]) == []
