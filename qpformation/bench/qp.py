"""Benchmarks of the QP safety filter against the closed-form law, and of its backends.

:func:`bench_rows` measures, in one run, on random tree formations
(:func:`qpformation.scenarios.random_tree` with jitter, so that a realistic share of the
robots have active constraints):

- the centralised team QP's step (``qp-central``, OSQP set up once and updated) at
  3 to 1,000 robots, its ratio to the per-robot ``exact`` team step on the same state
  and to the Robotarium simulator's centralised QP (:data:`ROBOTARIUM_MS`);
- the closed-form law's team step and the ``exact`` filter's team step at every size,
  and their ratio (target: within 1.5× at 1,000 and 10,000 robots; the team step at
  100 robots under 1 ms);
- each per-robot backend's team step and per-robot cost (the mean wrapper time of a
  robot's solve, ``info["solve_time"]``), beside the raw solver on the very same
  problems (target: wrapper within 1.3× of raw). These backends loop over the robots,
  so they are measured at the ``loop_sizes`` only (10 and 100 by default);
- raw solver figures: daqp direct, qpsolvers + daqp, OSQP set up once and updated
  (the backend's settings, and OSQP's defaults), a cvxpy DPP re-solve, the exact
  backend's pure-Python single solve and its vectorised cost per robot.

Times are the best, over ``repeats`` rounds, of the mean over enough calls to last
about ``min_time`` seconds; the closed-form and filter steps are timed in alternation
so that both see the same machine load.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import numpy as np

from .._io import silenced
from ..controllers.central import CentralisedQP
from ..controllers.closed_form import ClosedFormSwitching
from ..controllers.qp_filter import QPSafetyFilter
from ..errors import BackendNotAvailable, QPFormationWarning
from ..laws import team_terms
from ..model.cars import CarLike, Unicycle
from ..model.library import random_tree
from ..model.views import perfect_views
from ..qp.backends import available_backends
from ..qp.cvxpy_ import CLARABEL_DEFAULTS, ParametrizedQP
from ..qp.exact import solve_many, solve_single
from ..qp.options import FilterOptions
from ..qp.osqp_ import DEFAULTS
from ..qp.problem import QPBatch
from ..qp.rows import assemble
from .timing import time_calls

__all__ = ["ROBOTARIUM_MS", "bench_rows"]

NAN = float("nan")
_COLUMNS = ("size", "row", "team_step_ms", "per_robot_us", "qp_robots", "raw_us", "ratio",
            "target", "note")


def _row(**kw: Any) -> dict[str, Any]:
    out: dict[str, Any] = {c: NAN for c in _COLUMNS}
    out.update(target="", note="")
    out.update(kw)
    return out


def _best(fns: Sequence[Callable[[], Any]], repeats: int, min_time: float) -> list[float]:
    """Best per-call time of each function, timed in alternation (:func:`.timing.time_calls`)."""
    return time_calls(fns, repeats, min_time, min)


def _scenario(n: int, seed: int, jitter: float) -> Any:

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", QPFormationWarning)
        return random_tree(n, seed=seed, jitter=jitter)


def _problems(batch: QPBatch) -> list[tuple[Any, Any, Any, Any]]:
    """Each robot's compact problem ``(P, q, A, b)`` from a batch (padding dropped)."""
    A, b, kinds = batch.A, batch.h, batch.kinds
    out = []
    for j in range(batch.size):
        keep = kinds[j] >= 0
        out.append((np.eye(2), batch.q[j].copy(), A[j][keep].copy(), b[j][keep].copy()))
    return out


def _raw_daqp(probs: list[tuple[Any, Any, Any, Any]]) -> Callable[[], None]:
    import daqp

    args = [(P, q, np.ascontiguousarray(A), b, np.full(len(b), -1e30),
             np.zeros(len(b), dtype=np.intc)) for P, q, A, b in probs]

    def run() -> None:
        for P, q, A, bu, bl, sense in args:
            daqp.solve(P, q, A, bu, bl, sense)
    return run


def _raw_qpsolvers(probs: list[tuple[Any, Any, Any, Any]], solver: str) -> Callable[[], None]:
    import qpsolvers

    def run() -> None:
        for P, q, A, b in probs:
            qpsolvers.solve_qp(P, q, A, b, solver=solver)
    return run


def _raw_osqp(probs: list[tuple[Any, Any, Any, Any]], settings: dict[str, Any]
              ) -> Callable[[], None]:
    import osqp
    import scipy.sparse as sp

    solvers = []
    for P, q, A, b in probs:
        s = osqp.OSQP()
        r = len(b)
        Ad = sp.csc_matrix((A.ravel(order="F"), np.tile(np.arange(r), 2),
                            np.array([0, r, 2 * r])), shape=(r, 2))
        Pd = sp.csc_matrix((np.array([P[0, 0], P[0, 1], P[1, 1]]), np.array([0, 0, 1]),
                            np.array([0, 1, 3])), shape=(2, 2))
        s.setup(Pd, q, Ad, np.full(r, -np.inf), b, **settings)
        solvers.append((s, q, b, Pd.data.copy(), Ad.data.copy()))

    def run() -> None:
        # what a robot updates every step: its rows, right-hand sides, nominal, Hessian
        for s, q, b, Px, Ax in solvers:
            s.update(q=q, u=b, Px=Px, Ax=Ax)
            s.solve(raise_error=False)
    return run


def _raw_cvxpy(probs: list[tuple[Any, Any, Any, Any]], solver: str, options: dict[str, Any]
               ) -> Callable[[], None]:

    cache: dict[int, ParametrizedQP] = {}
    work = []
    for _, q, A, b in probs:
        prm = cache.get(len(b)) or cache.setdefault(len(b), ParametrizedQP(len(b)))
        work.append((prm, q, A, b))

    def run() -> None:
        for prm, q, A, b in work:
            prm.q.value = q
            prm.c.value = np.zeros(2)
            prm.A.value = A
            prm.b.value = b
            prm.problem.solve(solver=solver, **options)
    return run


def _raw_exact_single(probs: list[tuple[Any, Any, Any, Any]]) -> Callable[[], None]:
    lists = [(P.tolist(), q.tolist(), A.tolist(), b.tolist()) for P, q, A, b in probs]

    def run() -> None:
        for P, q, A, b in lists:
            solve_single(P, q, A, b)
    return run


def bench_rows(sizes: Sequence[int] = (10, 100, 1000, 10000), repeats: int | None = 5, *,
               seed: int = 0, jitter: float = 0.3, loop_sizes: Sequence[int] = (10, 100),
               min_time: float = 0.02, backends: Sequence[str] | None = None,
               central_sizes: Sequence[int] = (3, 10, 30, 100, 1000)
               ) -> list[dict[str, Any]]:
    """Measure the filter's team step and its backends; one dict per table row.

    Parameters
    ----------
    sizes : sequence of int
        Team sizes for the closed-form and ``exact`` team steps.
    repeats : int, optional
        Rounds of timing (the best is kept); None: 5.
    seed : int
        Seed of the random formations (a small team with no active constraint at this
        seed takes the next seed that has one, noted in the row).
    jitter : float
        Uniform jitter [m] of the robots around their set-points (0.3 m puts about an
        eighth of the robots in an active constraint).
    loop_sizes : sequence of int
        Sizes at which the per-robot backends (osqp, cvxpy, qpsolvers) are measured.
    min_time : float
        Target duration [s] of one timing round.
    backends : sequence of str, optional
        Per-robot backends to measure (default: the installed ones of ``osqp``,
        ``cvxpy``, ``qpsolvers``).
    central_sizes : sequence of int
        Team sizes for the centralised team QP (``qp-central``, OSQP, both conditions),
        beside the per-robot ``exact`` team step on the same state and the Robotarium
        reference (:data:`ROBOTARIUM_MS`).

    Returns
    -------
    list of dict
        Keys ``size``, ``row``, ``team_step_ms``, ``per_robot_us``, ``qp_robots``,
        ``raw_us``, ``ratio``, ``target``, ``note`` (strings and floats; NaN where a
        column does not apply).
    """
    repeats = 5 if repeats is None else int(repeats)
    installed = available_backends()
    if backends is None:
        backends = [b for b in ("osqp", "cvxpy", "qpsolvers") if b in installed]
    rows: list[dict[str, Any]] = []
    for n in sizes:
        for s in range(seed, seed + 50):
            sc = _scenario(int(n), s, jitter)
            net = sc.network
            views = perfect_views(net, sc.initial_positions())
            ex = QPSafetyFilter(backend="exact")
            ex.reset(net, sc.dt)
            out = ex.compute(net, views)
            k = int((out.modes > 0).sum())
            if k:
                break
        seed_note = f"seed {s}" if s != seed else ""
        cf = ClosedFormSwitching()
        sx = QPSafetyFilter(backend="exact", safety="sampled")
        sx.reset(net, sc.dt)
        t_cf, t_ex, t_sx = _best([partial(cf.compute, net, views),
                                  partial(ex.compute, net, views),
                                  partial(sx.compute, net, views)], repeats, min_time)
        rows.append(_row(size=float(n), row="closed-form team step", team_step_ms=t_cf * 1e3,
                         per_robot_us=t_cf / n * 1e6, qp_robots=0.0, note=seed_note))
        rows.append(_row(size=float(n), row="qp-exact team step", team_step_ms=t_ex * 1e3,
                         per_robot_us=t_ex / n * 1e6, qp_robots=float(k),
                         ratio=t_ex / t_cf,
                         target="ratio ≤ 1.5 (n ≥ 1000); < 1 ms at n = 100",
                         note="ratio = exact / closed-form team step"))
        rows.append(_row(size=float(n), row="qp-exact sampled team step",
                         team_step_ms=t_sx * 1e3, per_robot_us=t_sx / n * 1e6,
                         ratio=t_sx / t_cf, note="safety='sampled'; ratio to closed-form"))
        rows += _turning_rows(sc, repeats, min_time)
        opts = FilterOptions()
        terms = team_terms(net, views, opts.gain)
        batch = assemble(net, terms, opts, views)
        if k:

            (t_vec,) = _best([partial(solve_many, None, batch.u_nom, batch.gx, batch.gy,
                                      batch.h)], repeats, min_time)
            rows.append(_row(size=float(n), row="raw exact vectorised solve",
                             per_robot_us=t_vec / k * 1e6, qp_robots=float(k),
                             note="exact.solve_many per QP robot"))
        if n not in loop_sizes or not k:
            continue
        probs = _problems(batch)
        (t_single,) = _best([_raw_exact_single(probs)], repeats, min_time)
        rows.append(_row(size=float(n), row="raw exact pure-Python single solve",
                         raw_us=t_single / k * 1e6, qp_robots=float(k)))
        for name in backends:
            rows += _bench_backend(name, n, net, views, batch, probs, k, repeats, min_time,
                                   QPSafetyFilter)
    for n in central_sizes:
        rows += _bench_central(int(n), seed, jitter, repeats, min_time, QPSafetyFilter)
    return rows


def _turning_rows(sc: Any, repeats: int, min_time: float) -> list[dict[str, Any]]:
    """The sampled filter's team step on the same tree of unicycles and of cars.

    Each against the closed-form law's on the same robots and views (random headings,
    seeded), in alternation: the ratio the target (≤ 2.5 at 1,000 robots and more) is
    about.
    """
    n = sc.network.n
    heads = np.random.default_rng(n).uniform(-np.pi, np.pi, n)
    out = []
    for kind, model in (("unicycles", Unicycle()), ("cars", CarLike())):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", QPFormationWarning)
            tsc = sc.replace(robot=model, headings=dict(zip(sc.robots, heads.tolist())))
        net = tsc.network
        views = perfect_views(net, tsc.initial_positions(), headings=heads)
        cf = ClosedFormSwitching()
        sx = QPSafetyFilter(backend="exact", safety="sampled")
        sx.reset(net, tsc.dt)
        k = int((sx.compute(net, views).info["rows"] > 0).sum())
        t_cf, t_sx = _best([partial(cf.compute, net, views), partial(sx.compute, net, views)],
                           repeats, min_time)
        out.append(_row(size=float(n), row=f"qp-exact sampled team step, {kind}",
                        team_step_ms=t_sx * 1e3, per_robot_us=t_sx / n * 1e6,
                        qp_robots=float(k), ratio=t_sx / t_cf, target="ratio ≤ 2.5 (n ≥ 1000)",
                        note=f"ratio to closed-form on the same {kind}"))
    return out


#: Team step [ms] of the Robotarium simulator's centralised barrier-certificate QP
#: (cvxopt), measured on the project's benchmark machine, by team size.
ROBOTARIUM_MS = {3: 0.63, 10: 1.5, 30: 9.0, 100: 270.0}


def _bench_central(n: int, seed: int, jitter: float, repeats: int, min_time: float,
                   factory: Any) -> list[dict[str, Any]]:
    """The centralised team QP's step (OSQP, updated) at one size, both conditions."""
    for s in range(seed, seed + 200):
        sc = _scenario(n, s, jitter)
        net = sc.network
        views = perfect_views(net, sc.initial_positions())
        probe = CentralisedQP(safety="sampled")       # a state with rows of both kinds
        probe.reset(net, sc.dt)
        if probe.problem(net, views).in_qp.any():
            break
    note = f"seed {s}; " if s != seed else ""
    ex = factory(backend="exact")
    ex.reset(net, sc.dt)
    ctrls = []
    for safety in ("paper", "sampled"):
        c = CentralisedQP(safety=safety)
        c.reset(net, sc.dt)
        c.compute(net, views)                           # set up once, then updated
        ctrls.append(c)
    with silenced():
        t_ex, t_p, t_s = _best([partial(ex.compute, net, views)]
                               + [partial(c.compute, net, views) for c in ctrls],
                               repeats, min_time)
    ref = ROBOTARIUM_MS.get(n)
    out = []
    for c, t in zip(ctrls, (t_p, t_s)):
        pr = c.last_problem
        k = float(pr.in_qp.sum()) if pr is not None else NAN
        rows_ = pr.rows if pr is not None else 0
        r = _row(size=float(n), row=f"qp-central {c.safety} team step", team_step_ms=t * 1e3,
                 per_robot_us=t / n * 1e6, qp_robots=k, ratio=t / t_ex,
                 note=f"{note}{rows_} rows; ratio = central / qp-exact team step "
                      f"({t_ex * 1e3:.3g} ms)"
                      + (f"; Robotarium {ref} ms: {ref / (t * 1e3):.0f}× faster" if ref else ""))
        if c.safety == "paper" and n == 100:
            r.update(target="≤ 2.7 ms at n = 100 (100× the Robotarium)")
        if c.safety == "paper" and n == 1000:
            r.update(target="< 30 ms at n = 1000")
        out.append(r)
    return out


def _bench_backend(name: str, n: int, net: Any, views: Any, batch: QPBatch,
                   probs: list[tuple[Any, Any, Any, Any]], k: int, repeats: int,
                   min_time: float, factory: Any) -> list[dict[str, Any]]:
    try:
        ctrl = factory(backend=name)
    except BackendNotAvailable as exc:
        return [_row(size=float(n), row=f"qp-{name}", note=f"skipped: {exc}")]
    ctrl.reset(net, 0.05)
    ctrl.compute(net, views)
    solve_times: list[float] = []

    def step() -> None:
        out = ctrl.compute(net, views)
        solve_times.append(float(out.info["solve_time"][batch.rows_of].mean()))

    raws: list[tuple[str, Callable[[], None]]] = []
    if name == "osqp":

        raws.append(("raw OSQP updated (backend settings)",
                     _raw_osqp(probs, {**DEFAULTS})))
        raws.append(("raw OSQP updated (OSQP defaults)",
                     _raw_osqp(probs, {"verbose": False})))
    elif name == "cvxpy":

        raws.append(("raw cvxpy DPP re-solve (CLARABEL, backend settings)",
                     _raw_cvxpy(probs, "CLARABEL", dict(CLARABEL_DEFAULTS))))
    elif name == "qpsolvers":
        raws.append(("raw daqp direct", _raw_daqp(probs)))
        raws.append(("raw qpsolvers + daqp", _raw_qpsolvers(probs, "daqp")))
    with silenced():
        times = _best([step] + [r for _, r in raws], repeats, min_time)
    per = min(solve_times) if solve_times else NAN
    out = [_row(size=float(n), row=f"qp-{name} team step", team_step_ms=times[0] * 1e3,
                per_robot_us=per * 1e6, qp_robots=float(k),
                note="per_robot_us = mean wrapper time of one robot's solve")]
    ref = {"osqp": 0, "cvxpy": 0, "qpsolvers": 1}[name]
    for i, (label, _) in enumerate(raws):
        raw = times[1 + i] / k
        r = _row(size=float(n), row=label, raw_us=raw * 1e6, qp_robots=float(k))
        if i == ref:
            r.update(ratio=per / raw, target="wrapper / raw ≤ 1.3",
                     note=f"ratio = qp-{name} per-robot cost / this")
        out.append(r)
    return out
