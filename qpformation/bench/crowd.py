"""``qpformation bench --crowd``: the sampled filter's step against ORCA's on dense crowds.

Both controllers step the same crowd (:func:`dense_crowd`): ``N`` point robots on a
jittered grid 0.45 m apart (every robot with neighbours within the search radius),
each heading for its own goal 10 m away, every pair kept 0.4 m apart
(:class:`~qpformation.Collisions`), dt 0.05 s, 1 m/s. The time is the controller's
``compute`` alone, the median over the steps of a short run (``SimResult.control_time``:
the neighbour search, the rows, the QPs and the scale-back for the filter; setting
the agents, ``doStep`` and reading the velocities for ORCA), and their ratio in the
same run.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..controllers.orca_ import OrcaController
from ..controllers.qp_filter import QPSafetyFilter
from ..model.collisions import Collisions, close_pairs
from ..model.graphs import ConstraintGraph, FormationGraph
from ..model.robots import SingleIntegrator
from ..model.scenario import Scenario
from ..sim.run import simulate

__all__ = ["crowd_rows", "dense_crowd"]


def dense_crowd(n: int, steps: int = 20, seed: int = 0, spacing: float = 0.45,
                dt: float = 0.05) -> Scenario:
    """``n`` robots on a jittered square grid ``spacing`` [m] apart, goals 10 m away.

    Every pair is kept 0.4 m apart (critical from 0.6 m, the sidestep rule at 1.75
    rad); the run lasts ``steps`` control periods of ``dt`` [s].
    """
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(n))
    k = np.arange(n)
    q = np.stack([k % side, k // side], axis=1) * spacing
    q = q + rng.uniform(-0.02, 0.02, q.shape)
    ang = rng.uniform(-math.pi, math.pi, n)
    goal = q + 10.0 * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    names = [f"C{i}" for i in range(n)]
    trees = [FormationGraph(lead=nm, goal=(float(g[0]), float(g[1])))
             for nm, g in zip(names, goal)]
    return Scenario(formation=trees, constraints=ConstraintGraph(()),
                    initial={nm: (float(p[0]), float(p[1])) for nm, p in zip(names, q)},
                    robot=SingleIntegrator(1.0), duration=steps * dt, dt=dt,
                    collisions=Collisions(0.4, 0.6, sidestep=1.75), name=f"dense_crowd_{n}")


def crowd_rows(sizes: Sequence[int] = (100, 1000, 10000), steps: int = 20
               ) -> list[dict[str, Any]]:
    """One row per ``N``: median step [ms] of the sampled filter and of ORCA, their ratio.

    ORCA (``pyrvo``) is left out, with a note, where it is not installed.
    """
    try:
        orca: Any = OrcaController()
    except ImportError:                     # MissingExtraError: pyrvo is not installed
        orca = None
    rows = []
    for n in sizes:
        sc = dense_crowd(int(n), steps)
        res = simulate(sc, QPSafetyFilter(safety="sampled"))
        ours = float(np.median(res.control_time[1:-1])) * 1e3
        row: dict[str, Any] = {"N": int(n), "pairs/robot": _pairs(sc), "sampled [ms]": ours}
        if orca is not None:
            theirs = float(np.median(simulate(sc, orca).control_time[1:-1])) * 1e3
            row["orca [ms]"] = theirs
            row["sampled/orca"] = ours / theirs
        else:
            row["orca [ms]"] = "pyrvo missing: pip install 'qpformation[orca]'"
        rows.append(row)
    return rows


def _pairs(sc: Scenario) -> float:
    """Close pairs per robot at the start (within the search radius, 0.5 m)."""
    a, _ = close_pairs(sc.initial_positions(), 0.5 + 1e-6)
    return 2.0 * len(a) / max(sc.network.n, 1)
