"""Benchmarks at scale: building a large team's graphs, a big sweep's memory, a huge sweep's start.

``qpformation bench --scale`` prints the three rows:

- :func:`graphs_row`: the best of three wall times of building the formation graph
  of a random tree of ``n`` robots, one range constraint per tree edge, their
  constraint graph and the set-points;
- :func:`memory_row`: a batched sweep of random trees of 30 robots, one stop each,
  run with :func:`~qpformation.simulate_batch_iter` keeping one summary row per run, in
  a process of its own: its wall times and peak resident memory;
- :func:`first_run_row`: the seconds from starting ``qpformation compare`` on a sweep
  of ``instances`` small teams to its first run file (the compare is then stopped).
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InvalidInputError
from ..model.constraints import RangeConstraint
from ..model.graphs import ConstraintGraph, FormationGraph

__all__ = ["first_run_row", "graphs_row", "memory_row"]


def graphs_row(n: int = 100_000) -> dict[str, Any]:
    """Seconds to build the graphs of a random tree of ``n`` robots (best of three)."""
    names = [f"R{k}" for k in range(n)]
    rng = np.random.default_rng(0)
    parents = [int(rng.integers(0, k)) for k in range(1, n)]
    edges = [(names[p], names[k + 1], (0.0, -1.0)) for k, p in enumerate(parents)][::-1]
    best = {"formation graph [s]": np.inf, "range constraints [s]": np.inf,
            "constraint graph [s]": np.inf, "set-points [s]": np.inf}
    for _ in range(3):
        t0 = time.perf_counter()
        f = FormationGraph(lead="R0", goal=(0.0, 6.0), edges=edges)
        t1 = time.perf_counter()
        cons = [RangeConstraint(b, a) for a, b, _ in edges]
        t2 = time.perf_counter()
        ConstraintGraph(cons)
        t3 = time.perf_counter()
        f.setpoints()
        t4 = time.perf_counter()
        for key, took in zip(best, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
            best[key] = min(best[key], took)
    return {"row": f"graphs of {n:,} robots", **{k: float(v) for k, v in best.items()}}


_MEMORY = """
import json, resource, sys, time, warnings
import numpy as np
import qpformation as qf
from qpformation.controllers import make_controller
instances, duration, controller = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3]
rng = np.random.default_rng(0)
t0 = time.perf_counter()
with warnings.catch_warnings():
    warnings.simplefilter("ignore", qf.QPFormationWarning)
    sweep = [qf.scenarios.random_tree(
        30, seed=k, jitter=0.35, duration=duration,
        faults=[qf.Stop(f"R{int(rng.integers(1, 30))}", float(rng.uniform(0, duration / 2)),
                        float(rng.uniform(1, duration / 2)))]) for k in range(instances)]
built = time.perf_counter() - t0
t0 = time.perf_counter()
rows = {j: qf.metrics.summary(r)
        for j, r in qf.simulate_batch_iter(sweep, make_controller(controller))}
ran = time.perf_counter() - t0
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
print(json.dumps({"built [s]": built, "ran [s]": ran, "peak memory [GiB]": peak,
                  "runs": len(rows)}))
"""


def memory_row(instances: int = 10_000, duration: float = 60.0,
               controller: str = "qp-exact") -> dict[str, Any]:
    """A batched sweep's wall times and peak memory (Linux ``ru_maxrss``), in its own process."""
    out = subprocess.run([sys.executable, "-c", _MEMORY, str(int(instances)), str(duration),
                          controller], capture_output=True, text=True)
    if out.returncode:
        raise InvalidInputError(f"memory_row: the sweep failed: {out.stderr.strip()[-300:]}")
    return {"row": f"{controller}: {instances:,} sweeps of 30 robots, {duration:g} s",
            **json.loads(out.stdout.strip().splitlines()[-1])}


_SWEEP = """
[experiment]
name = "first-run"
seed = 1

[scenario]
builtin = "random_tree"
duration = 1.0
dt = 0.1
goal_distance = 1.0

[sweep]
instances = {instances}
robots = [4, 8]

[[controllers]]
name = "closed-form"
"""


def first_run_row(instances: int = 1_000_000, options: tuple[str, ...] = ("--jobs", "1")
                  ) -> dict[str, Any]:
    """Seconds from starting ``qpformation compare`` on a large sweep to its first run file."""
    folder = Path(tempfile.mkdtemp(prefix="qpformation-first-run-"))
    try:
        exp = folder / "sweep.toml"
        exp.write_text(_SWEEP.format(instances=int(instances)))
        out = folder / "out"
        t0 = time.monotonic()
        proc = subprocess.Popen([sys.executable, "-m", "qpformation", "compare", str(exp),
                                 "--out", str(out), "--no-progress", *options],
                                stderr=subprocess.PIPE)
        while not ((out / "runs").is_dir() and any((out / "runs").glob("*.json"))):
            if proc.poll() is not None:
                _, err = proc.communicate()
                raise InvalidInputError(f"first_run_row: compare ended first: "
                                        f"{err.decode().strip()[-300:]}")
            time.sleep(0.005)
        took = time.monotonic() - t0
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=120)
        return {"row": f"first run file of a {instances:,}-instance sweep",
                "seconds": took}
    finally:
        shutil.rmtree(folder, ignore_errors=True)
