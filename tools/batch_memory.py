"""Peak memory of a large batched sweep whose rows are computed as its chunks finish.

``python tools/batch_memory.py [INSTANCES] [DURATION] [CONTROLLER]`` builds INSTANCES
(default 10,000) random trees of 30 robots, DURATION [s] long (default 60), one stop
each, runs them with :func:`qpformation.simulate_batch_iter` (chunks from the default
memory budget), keeps one summary row per run and drops its trajectory, and prints
the wall times and the process's peak resident memory (``ru_maxrss``, Linux: KiB).
"""

from __future__ import annotations

import resource
import sys
import time
import warnings

import numpy as np

import qpformation as qf
from qpformation.controllers import make_controller


def main(instances: int = 10_000, duration: float = 60.0, controller: str = "qp-exact") -> None:
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.QPFormationWarning)
        sweep = [qf.scenarios.random_tree(
            30, seed=k, jitter=0.35, duration=duration,
            faults=[qf.Stop(f"R{int(rng.integers(1, 30))}", float(rng.uniform(0, duration / 2)),
                            float(rng.uniform(1, duration / 2)))])
            for k in range(instances)]
    built = time.perf_counter() - t0
    rss_built = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    t0 = time.perf_counter()
    rows = {j: qf.metrics.summary(res)
            for j, res in qf.simulate_batch_iter(sweep, make_controller(controller))}
    ran = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    print(f"{controller}: {len(rows)} instances x 30 robots x {duration:g} s: built in "
          f"{built:.1f} s ({rss_built:.2f} GiB), ran in {ran:.1f} s, peak RSS {peak:.2f} GiB")


if __name__ == "__main__":
    args = sys.argv[1:]
    main(int(args[0]) if args else 10_000, float(args[1]) if len(args) > 1 else 60.0,
         args[2] if len(args) > 2 else "qp-exact")
