"""Time building the graphs of a large random tree: ``python tools/bench_graphs.py [N]``.

Builds a ``FormationGraph`` of ``N`` robots (default 100,000; each follows a uniformly
drawn earlier robot, edges given in reverse order), the ``RangeConstraint`` of every
tree edge and their ``ConstraintGraph``, then the set-points, and prints the best of
three wall times [s] of each. Run it as ``PYTHONPATH=. python tools/bench_graphs.py``
from the repository root to time this checkout (it prints the package it timed).
"""

from __future__ import annotations

import sys
import time

import numpy as np

import qpformation as qf


def main(n: int) -> None:
    names = [f"R{k}" for k in range(n)]
    rng = np.random.default_rng(0)
    parents = [int(rng.integers(0, k)) for k in range(1, n)]
    edges = [(names[p], names[k + 1], (0.0, -1.0)) for k, p in enumerate(parents)][::-1]
    best = {"FormationGraph": np.inf, "RangeConstraint x (n-1)": np.inf,
            "ConstraintGraph": np.inf, "setpoints": np.inf}
    for _ in range(3):
        t0 = time.perf_counter()
        f = qf.FormationGraph(lead="R0", goal=(0.0, 6.0), edges=edges)
        t1 = time.perf_counter()
        cons = [qf.RangeConstraint(b, a) for a, b, _ in edges]
        t2 = time.perf_counter()
        qf.ConstraintGraph(cons)
        t3 = time.perf_counter()
        f.setpoints()
        t4 = time.perf_counter()
        for key, dt in zip(best, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            best[key] = min(best[key], dt)
    print(f"{n} robots ({qf.__file__})")
    for key, dt in best.items():
        print(f"  {key:<26}{dt:8.3f} s")
    print(f"  {'graphs in total':<26}{sum(list(best.values())[:3]):8.3f} s")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100_000)
