"""``qpformation bench``: timings of the control laws and of the simulator.

For random tree formations (:func:`qpformation.scenarios.random_tree`, a range
constraint on every tree edge, start positions jittered so that a share of the
robots is CRITICAL or UNSAFE) it measures, in one run:

- the closed-form law's team step (``controller.compute`` on one set of views),
- one whole simulator step (the time of ``simulate``'s stepping loop over a short
  run, divided by its steps; the one-off set-up and result assembly are excluded),
- the simulator's own overhead: the simulator step minus the control law's time
  inside it (sensing, robot model, faults, recording).

Times are medians over repeats, per step and per robot. The QP filter's rows come
from :mod:`qpformation.bench.qp`. :func:`navigation_rows` times the lead's
potential gradient: the quadratic one (eq. 3's ``∇φ = q − q_goal``) against the
navigation function of a sphere world (ref. [9]) on the same points, in one run, and
prints the ratio.

With ``batch=True`` (``qpformation bench --batch``) it times instead one sweep of
random tree formations (:func:`batch_sweep`: 4–30 robots, one :class:`~qpformation.Stop`
each) run one by one with :func:`~qpformation.simulate` and batched with
:func:`~qpformation.simulate_batch_iter`, for each controller, in one run, and prints
the ratio (:func:`batch_rows`).
"""

from __future__ import annotations

import functools
import hashlib
import statistics
import time
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..controllers.closed_form import ClosedFormSwitching
from ..controllers.registry import make_controller
from ..errors import UnsafeStartWarning
from ..model.faults import Stop
from ..model.library import random_tree
from ..model.potentials import lead_gradient
from ..model.scenario import Scenario
from ..model.sensing import Sensing
from ..model.views import perfect_views
from ..model.world import NavigationFunction, SphereWorld
from ..sim.batch import simulate_batch_iter
from ..sim.result import SimResult
from ..sim.run import simulate
from . import qp as benchmarks
from .costs import cost_rows, load_average
from .scale import first_run_row, graphs_row, memory_row
from .timing import time_call

__all__ = ["NOISY", "batch_rows", "batch_sweep", "bench_scenario", "bench_world",
           "closed_form_rows", "main", "navigation_rows", "print_rows"]


#: The noisy sweep's sensing: 1 cm noise, 0.1 s latency, 10 % of messages lost (as
#: the imperfect instances of the shipped ``montecarlo`` experiment).
NOISY = Sensing(noise_std=0.01, latency=0.1, loss_probability=0.1)


def bench_scenario(n: int, seed: int = 0, steps: int = 20):
    """A random tree of ``n`` robots, jittered so some constraints are active, ``steps`` long.

    Some robots start in the unsafe region on purpose; the warning is silenced.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnsafeStartWarning)
        return random_tree(n, seed=seed, jitter=0.35, duration=steps * 0.05, dt=0.05,
                           name=f"bench_{n}")


def closed_form_rows(sizes: Sequence[int], repeats: int | None = None) -> list[dict[str, Any]]:
    """Timing rows of the closed-form law and of the simulator, one per team size."""
    rows = []
    for n in sizes:
        reps = repeats or (15 if n <= 1000 else 7)
        sc = bench_scenario(n)
        net = sc.network
        ctrl = ClosedFormSwitching(gain=1.0)
        ctrl.reset(net, sc.dt)
        views = perfect_views(net, sc.initial_positions())
        t_law = time_call(functools.partial(ctrl.compute, net, views), reps)
        sim_steps = sc.steps + 1
        walls, laws = [], []
        for _ in range(max(3, reps // 3)):
            res = simulate(sc, ctrl)
            walls.append(res.meta["timing"]["loop"] / sim_steps)
            laws.append(float(np.mean(res.control_time)))
        t_sim = statistics.median(walls)
        t_law_in_sim = statistics.median(laws)
        modes = np.bincount(res.modes.ravel(), minlength=3) / res.modes.size
        rows.append({
            "robots": n, "what": "closed-form law, team step",
            "step [µs]": t_law * 1e6, "per robot [µs]": t_law / n * 1e6,
            "sim step [µs]": t_sim * 1e6,
            "sim overhead [µs]": (t_sim - t_law_in_sim) * 1e6,
            "overhead / law": (t_sim - t_law_in_sim) / t_law_in_sim,
            "share critical+unsafe": float(modes[1] + modes[2]),
        })
    return rows


def bench_world(obstacles: int = 10, seed: int = 0) -> NavigationFunction:
    """A navigation function of a 10 m sphere world with ``obstacles`` random disks.

    Disks of radius 0.3–1.0 m, drawn uniformly in the bounds and kept 0.2 m from each
    other and from the bounds; the goal is (0, 8) m (kept free).
    """
    rng = np.random.default_rng(seed)
    goal = np.array([0.0, 8.0])
    obs: list[tuple[tuple[float, float], float]] = []
    while len(obs) < obstacles:
        r = float(rng.uniform(0.3, 1.0))
        c = rng.uniform(-10.0, 10.0, size=2)
        if (np.linalg.norm(c) + r + 0.2 > 10.0 or np.linalg.norm(c - goal) < r + 0.5
                or any(np.linalg.norm(c - np.asarray(oc)) < r + orad + 0.2
                       for oc, orad in obs)):
            continue
        obs.append(((float(c[0]), float(c[1])), r))
    world = SphereWorld(bounds=((0.0, 0.0), 10.0), obstacles=obs, name="bench")
    return NavigationFunction(world, (0.0, 8.0))


def navigation_rows(points: int = 1000, obstacles: int = 10, repeats: int = 15,
                    rounds: int = 5, seed: int = 0) -> list[dict[str, Any]]:
    """The lead's gradient per robot: quadratic against the navigation function.

    ``points`` free points of :func:`bench_world` (one (n, 2) array); each round times
    :func:`~qpformation.potentials.lead_gradient` (``q − q_goal``, eq. 3's ``∇φ``) and
    :meth:`~qpformation.NavigationFunction.gradient` back to back (:func:`time_call`,
    medians of ``repeats``); the row gives the medians over ``rounds`` and the ratio of
    those medians, with the smallest and largest ratio of a round (target: 3).
    """
    nf = bench_world(obstacles, seed)
    rng = np.random.default_rng(seed + 1)
    (c0, r0) = nf.world.bounds
    q = np.empty((0, 2))
    while len(q) < points:
        cand = rng.uniform(-r0, r0, size=(4 * points, 2)) + np.asarray(c0)
        q = np.vstack([q, cand[nf.world.is_free(cand)]])
    q = q[:points]
    goal = np.asarray(nf.goal)
    quad, nav = [], []
    for _ in range(rounds):
        quad.append(time_call(functools.partial(lead_gradient, q, goal), repeats))
        nav.append(time_call(functools.partial(nf.gradient, q), repeats))
    tq, tn = statistics.median(quad), statistics.median(nav)
    ratios = [b / a for a, b in zip(quad, nav)]
    return [{
        "points": points, "obstacles": obstacles,
        "quadratic per robot [ns]": tq / points * 1e9,
        "navigation per robot [ns]": tn / points * 1e9,
        "ratio": tn / tq, "ratio min": min(ratios), "ratio max": max(ratios),
        "target": "ratio <= 3",
    }]


def batch_sweep(instances: int = 1000, *, seed: int = 0, duration: float = 10.0,
                sizes: tuple[int, int] = (4, 30), jitter: float = 0.35,
                sensing: Any = None) -> list[Scenario]:
    """The sweep of the batch benchmark: random trees, one stop each.

    Instance ``k`` is ``random_tree(n_k, seed=seed + k, jitter=jitter)`` with ``n_k``
    drawn uniformly in ``sizes`` (inclusive) and one :class:`~qpformation.Stop` of a
    random follower, starting uniformly in the first half of the run and lasting
    uniformly 1 s to half the run.

    Parameters
    ----------
    instances : int
        Number of scenarios.
    seed : int
        Seed of the draws.
    duration : float
        Simulated time of every instance [s] (control period 0.05 s).
    sizes : (int, int)
        Smallest and largest team.
    jitter : float
        Uniform jitter of the start positions [m] (some robots start CRITICAL or
        UNSAFE; the warning is silenced).
    sensing : sensing model, optional
        Every instance's :class:`~qpformation.Sensing` (default: perfect sensing).
    """
    rng = np.random.default_rng(seed)
    out = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnsafeStartWarning)
        for k in range(int(instances)):
            n = int(rng.integers(sizes[0], sizes[1] + 1))
            stop = Stop(f"R{int(rng.integers(1, n))}", float(rng.uniform(0.0, duration / 2)),
                        float(rng.uniform(1.0, max(duration / 2, 1.0))))
            out.append(random_tree(n, seed=seed + k, jitter=jitter, duration=duration,
                                   dt=0.05, faults=[stop], sensing=sensing,
                                   name=f"sweep_{k}"))
    return out


def _digest(result: SimResult) -> bytes:
    h = hashlib.sha1(result.positions.tobytes())
    h.update(result.modes.tobytes())
    return h.digest()


def batch_rows(instances: int = 1000, controllers: Sequence[str] = ("closed-form", "qp-exact"),
               *, seed: int = 0, duration: float = 10.0, batch_size: int | None = None,
               sensing: Any = None) -> list[dict[str, Any]]:
    """Time one sweep (:func:`batch_sweep`) run one by one and batched, per controller.

    One by one: :func:`~qpformation.simulate` on every instance with a fresh controller.
    Batched: :func:`~qpformation.simulate_batch_iter` on the whole sweep. Both produce
    every :class:`~qpformation.SimResult` (only a digest of each is kept, so memory
    stays small), and the row says whether the two agree bit for bit on every
    instance's positions and modes.

    Parameters
    ----------
    instances : int
        Scenarios in the sweep.
    controllers : sequence of str
        Experiment names of the controllers.
    seed, duration
        As :func:`batch_sweep`.
    batch_size : int, optional
        Passed to the batched run (default: from the memory budget).
    sensing : sensing model, optional
        Every instance's sensing (:func:`batch_sweep`); instance ``k`` runs with seed
        ``k``, alone and in the batch.

    Returns
    -------
    list of dict
        One row per controller: wall times [s] one by one and batched, their ratio
        (target: >= 10), the mean time per instance [ms] and whether they agree.
    """
    sweep = batch_sweep(instances, seed=seed, duration=duration, sensing=sensing)
    robots = sum(sc.network.n for sc in sweep)
    seeds = list(range(len(sweep)))
    rows = []
    for name in controllers:
        t0 = time.perf_counter()
        lone = [_digest(simulate(sc, make_controller(name), seed=k))
                for k, sc in enumerate(sweep)]
        t_lone = time.perf_counter() - t0
        t0 = time.perf_counter()
        batched: dict[int, bytes] = {}
        for j, res in simulate_batch_iter(sweep, make_controller(name), seeds=seeds,
                                          batch_size=batch_size):
            batched[j] = _digest(res)
        t_batch = time.perf_counter() - t0
        same = all(batched[j] == d for j, d in enumerate(lone))
        rows.append({
            "controller": name, "sensing": "perfect" if sensing is None else "noisy",
            "instances": len(sweep), "robots": robots,
            "steps": sweep[0].steps, "one by one [s]": t_lone, "batched [s]": t_batch,
            "ratio": t_lone / t_batch, "target": "ratio >= 10",
            "per instance [ms]": t_batch / len(sweep) * 1e3,
            "equal": "bit for bit" if same else "DIFFERENT",
        })
    return rows


def print_rows(rows: list[dict[str, Any]], title: str) -> None:
    """Print ``rows`` (dicts of one table) under ``title``, one column per key."""
    if not rows:
        return
    cols: list[str] = []
    for r in rows:
        cols += [c for c in r if c not in cols]
    def fmt(x: Any) -> str:
        if isinstance(x, float):
            return f"{x:.3g}" if abs(x) < 1e4 else f"{x:.0f}"
        return "" if x is None else str(x)
    table = [[fmt(r.get(c)) for c in cols] for r in rows]
    widths = [max(len(c), *(len(t[j]) for t in table)) for j, c in enumerate(cols)]
    print(title)
    print("  " + "  ".join(c.rjust(w) for c, w in zip(cols, widths)))
    for t in table:
        print("  " + "  ".join(x.rjust(w) for x, w in zip(t, widths)))
    print()


def main(sizes: Sequence[int] = (10, 100, 1000, 10000), repeats: int | None = None,
         qp: bool = True, batch: bool = False, scale: bool = False) -> list[dict[str, Any]]:
    """Run the benchmarks, print their tables and return every row.

    ``batch=True``: only the batch rows: the cost of a batched Monte Carlo phase by
    phase (:func:`~qpformation.bench.costs.cost_rows`), then the batch sweeps
    (:func:`batch_rows`, the closed-form law and the ``exact`` QP filter): 1,000
    instances with perfect sensing, and 200 with :data:`NOISY` sensing.
    ``scale=True``: only the rows at scale (:mod:`.scale`).
    """
    if scale:
        srows = [graphs_row(), memory_row(), first_run_row()]
        for r in srows:
            print_rows([r], f"{r.pop('row')}:")
        return srows
    if batch:
        crows = cost_rows()
        print_rows(crows, "the cost of one robot-step of a batched Monte Carlo, phase by phase "
                          f"(montecarlo, first 200 instances; load {load_average()}):")
        brows = batch_rows() + batch_rows(200, sensing=NOISY)
        print_rows(brows, "one sweep, one by one and batched (wall time of the whole sweep):")
        return crows + brows
    rows = closed_form_rows(sizes, repeats)
    print_rows(rows, "closed-form law and simulator (median per step):")
    nrows = navigation_rows()
    print_rows(nrows, "the lead's gradient, quadratic and navigation function (same run):")
    rows += nrows
    if qp:

        qrows = benchmarks.bench_rows(sizes=tuple(sizes), repeats=repeats or 5)
        print_rows(qrows, "QP safety filter (ratios measured in this run):")
        rows += qrows
    return rows
