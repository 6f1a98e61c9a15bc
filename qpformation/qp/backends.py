"""The backend registry and the one entry point, :func:`solve`.

A backend is named ``"exact"``, ``"osqp"``, ``"cvxpy"`` or ``"qpsolvers"``, with an
optional solver after a colon (``"cvxpy:OSQP"``, ``"qpsolvers:daqp"``). Each lives in
its own module, imported only when asked for; one that cannot be imported raises
:class:`~qpformation.BackendNotAvailable`.
"""

from __future__ import annotations

import importlib
import time
import warnings
from collections.abc import Callable, Sequence
from contextlib import nullcontext
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .._signals import interrupts_held
from ..errors import (
    InfeasibleQP,
    InvalidInputError,
    QPFormationWarning,
)
from ..model.network import Network
from . import exact
from .ladder import POLICIES, check_policy, climb, infeasible_error
from .problem import QPBatch, QPProblem, relax, relax_positivity, relax_rates
from .registry import BACKENDS, backend_kind, make_backend
from .solution import QPResult
from .status import QPStatus, RowKind

__all__ = ["Backend", "BatchSolution", "available_backends", "problem_error", "solve",
           "solve_batch", "solve_with"]

FloatArray = NDArray[np.float64]

class Backend(Protocol):
    """A QP backend: solves ``min ½uᵀPu + qᵀu  s.t.  A u ≤ b`` for one robot.

    A backend may also have ``solve_many(P, u0, gx, gy, h, keys, counts)`` for a whole
    batch at once (the exact backend's vectorised closed form); the others are called
    robot by robot by :func:`solve_batch`.

    Examples
    --------
    >>> import qpformation as qf
    >>> backend: qf.qp.Backend = qf.qp.make_backend("osqp")   # the protocol every backend follows
    >>> backend.name
    'osqp'
    """

    name: str

    def solve(self, P: FloatArray, q: FloatArray, A: FloatArray, b: FloatArray,
              key: Any = None) -> tuple[FloatArray | None, FloatArray | None, QPStatus]:
        """Return ``(x, z, status)``, status ``QPStatus.OPTIMAL`` or ``INFEASIBLE``.

        ``key`` names the robot whose persistent solver objects (if any) to use.
        """
        ...


def available_backends(solvers: bool = False) -> list[str]:
    """The per-robot backends installed here (:data:`~.registry.BACKENDS`).

    Parameters
    ----------
    solvers : bool
        Also list ``"cvxpy:SOLVER"`` and ``"qpsolvers:SOLVER"`` for every QP solver
        those packages have installed (refused ones left out).

    Examples
    --------
    >>> import qpformation as qf
    >>> {"exact", "osqp"} <= set(qf.qp.available_backends())
    True
    """
    out = []
    for kind, entry in BACKENDS.items():
        if entry.robot is None:
            continue
        try:
            importlib.import_module(entry.package)
        except ImportError:
            continue
        out.append(kind)
        if solvers and kind == "qpsolvers":
            import qpsolvers

            from .qpsolvers_ import REFUSED
            out += [f"qpsolvers:{s}" for s in sorted(qpsolvers.available_solvers)
                    if s not in REFUSED]
        if solvers and kind == "cvxpy":
            import cvxpy as cp
            qp_solvers = {"CLARABEL", "OSQP", "DAQP", "PIQP", "PROXQP", "GUROBI", "MOSEK"}
            out += [f"cvxpy:{s}" for s in cp.installed_solvers() if s in qp_solvers]
    return out


@dataclass(frozen=True)
class BatchSolution:
    """What :func:`solve_batch` found for every robot of a :class:`QPBatch`.

    Attributes
    ----------
    x : ndarray (k, 2)
        Commands [m/s] (zero when stopped, NaN when left infeasible).
    z : ndarray (k, g)
        Duals ``λ ≥ 0`` of the batch's rows (0 for a relaxed positivity row).
    status : ndarray of int8 (k,)
        :class:`~qpformation.qp.QPStatus` of each robot.
    solve_time : ndarray (k,)
        Wall time [s] (a vectorised stage's time shared equally by its robots).

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.45]]))
    >>> solution = qf.qp.solve_batch(qf.qp.build_batch(net, views), qf.qp.make_backend("exact"))
    >>> isinstance(solution, qf.qp.BatchSolution)
    True
    """

    x: FloatArray
    z: FloatArray
    status: NDArray[np.int8]
    solve_time: FloatArray


def _pick(names: list[str] | None, rows: NDArray[np.intp]) -> list[str] | None:
    return None if names is None else [names[i] for i in rows]


def _names(batch: QPBatch, network: Network | None) -> list[str]:
    if network is None:
        return [f"row {int(r)}" for r in batch.rows_of]
    return [network.robots[int(r)] for r in batch.rows_of]


def _conditioned(gx: FloatArray, gy: FloatArray, h: FloatArray
                 ) -> tuple[NDArray[np.intp], FloatArray, FloatArray]:
    """One robot's rows as a solver should see them: unit normals, duplicates merged.

    Rows are scaled to unit normals (``a/‖a‖ · u ≤ b/‖a‖``); padding (``0·u ≤ b``,
    ``b ≥ 0``) is dropped; of rows whose normals agree to 1e-9 only the tightest is
    kept (nearly parallel rows stall iterative solvers such as OSQP). Returns the kept
    rows' indices, their unit rows (r, 2) and right-hand sides (r,); a kept row's dual
    ``λ`` on the unit row is ``λ/‖a‖`` on the original one.
    """
    norm = np.hypot(gx, gy)
    live = norm > 1e-12
    keep = np.flatnonzero(live | (h < 0))                  # 0·u ≤ b < 0: infeasible, kept
    n = np.where(live[keep], norm[keep], 1.0)
    A = np.stack([gx[keep] / n, gy[keep] / n], axis=-1)
    b = h[keep] / n
    if len(keep) > 1:
        order = np.argsort(b, kind="stable")                # tightest first
        A, b, keep = A[order], b[order], keep[order]
        dup = np.zeros(len(keep), dtype=bool)
        cos = A @ A.T
        for i in range(len(keep)):
            if not dup[i]:
                dup[i + 1:] |= cos[i, i + 1:] > 1.0 - 1e-9
        A, b, keep = A[~dup], b[~dup], keep[~dup]
    return keep, A, b


#: The statuses with which a backend's solve counts as solved.
_SOLVED = (QPStatus.OPTIMAL, QPStatus.DECIDED_EXACTLY)


def _loop_many(be: Backend, P: FloatArray | None, u0: FloatArray, gx: FloatArray,
               gy: FloatArray, h: FloatArray, keys: Sequence[Any], names: Sequence[str]
               ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray,
                          NDArray[np.bool_]]:
    """One backend call per robot, on its conditioned rows (:func:`_conditioned`).

    The last array says which robots the backend decided exactly (``DECIDED_EXACTLY``).
    """
    k, width = h.shape
    x = np.full((k, 2), np.nan)
    z = np.zeros((k, width))
    found = np.zeros(k, dtype=bool)
    decided = np.zeros(k, dtype=bool)
    times = np.zeros(k)
    norm = np.hypot(gx, gy)
    with getattr(be, "silenced", nullcontext)(), interrupts_held():  # Ctrl-C waits for the step
        for j in range(k):
            t0 = time.perf_counter()
            rows, A, b = _conditioned(gx[j], gy[j], h[j])
            Pj = np.eye(2) if P is None else np.array(P[j], dtype=float)
            try:
                xj, zj, st = be.solve(Pj, -u0[j], A, b, key=keys[j])
            except InvalidInputError as exc:
                raise type(exc)(f"robot {names[j]!r}: {exc}") from exc
            except Exception as exc:  # noqa: BLE001 - a backend that gives up
                xj, zj, st = _decided_exactly(be, Pj, -u0[j], A, b, f"{type(exc).__name__}: "
                                              f"{exc}")
            else:
                if st not in _SOLVED and st != QPStatus.INFEASIBLE:
                    xj, zj, st = _decided_exactly(be, Pj, -u0[j], A, b, f"status {st!r}")
                elif st in _SOLVED and (xj is None or not np.isfinite(xj).all()):
                    xj, zj, st = _decided_exactly(be, Pj, -u0[j], A, b, "no finite optimum")
            if st in _SOLVED and xj is not None:
                decided[j] = st == QPStatus.DECIDED_EXACTLY
                x[j] = xj
                if zj is not None:
                    z[j, rows] = zj / np.where(norm[j, rows] > 1e-12, norm[j, rows], 1.0)
                found[j] = True
            times[j] = time.perf_counter() - t0
    return x, z, found, times, decided


def _decided_exactly(be: Backend, P: FloatArray, q: FloatArray, A: FloatArray,
                     b: FloatArray, why: str
                     ) -> tuple[FloatArray | None, FloatArray | None, QPStatus]:
    """One robot's QP decided by the exact 2-variable solution (a backend gave up on it).

    A backend that raises, returns no verdict or returns a non-finite optimum does not
    end the run: the problem, two variables and a few rows, is solved by enumerating
    its active sets (:func:`~qpformation.qp.exact.solve_single`), status
    ``DECIDED_EXACTLY`` if it has an optimum, ``INFEASIBLE`` (the relaxation ladder
    goes on) if not. A :class:`~qpformation.QPFormationWarning` says so, once per
    backend object.
    """
    if not getattr(be, "_warned_gave_up", False):
        try:
            be._warned_gave_up = True  # type: ignore[attr-defined]
        except AttributeError:
            pass
        warnings.warn(f"QP backend {be.name!r} gave up on a robot's QP ({why}); it and any "
                      "other it gives up on are decided by the exact 2-variable solution "
                      "(status DECIDED_EXACTLY, counted in exact_decisions)",
                      QPFormationWarning, stacklevel=4)
    x, z, found = exact.solve_single(P, q, A, b)
    if found and x is not None:
        return np.array(x), np.maximum(np.array(z), 0.0), QPStatus.DECIDED_EXACTLY
    return None, None, QPStatus.INFEASIBLE


def _many(be: Backend, P: FloatArray | None, u0: FloatArray, gx: FloatArray, gy: FloatArray,
          h: FloatArray, keys: Sequence[Any], names: Sequence[str] | None,
          counts: NDArray[np.intp] | None = None
          ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_], FloatArray,
                     NDArray[np.bool_]]:
    many = getattr(be, "solve_many", None)
    if many is None:
        return _loop_many(be, P, u0, gx, gy, h, keys,
                          names if names is not None else [str(key) for key in keys])
    t0 = time.perf_counter()
    x, z, found = many(P, u0, gx, gy, h, keys, counts)
    k = len(h)
    return (x, z, found, np.full(k, (time.perf_counter() - t0) / max(k, 1)),
            np.zeros(k, dtype=bool))


def problem_error(problem: QPProblem) -> InfeasibleQP:
    """The ladder's :class:`~qpformation.InfeasibleQP` for one robot's problem, naming its rows."""
    hard = problem.kinds != RowKind.POSITIVITY
    return infeasible_error(f"robot {problem.robot!r}: its QP", problem.robot,
                            problem.row_labels(hard), problem.b[hard])


def _unnamed_problem(batch: QPBatch, j: int) -> QPProblem:
    keep = batch.kinds[j] >= 0
    kinds = batch.kinds[j][keep]
    labels = tuple("positivity" if kd == RowKind.POSITIVITY else f"row {i}"
                   for i, kd in zip(np.flatnonzero(keep), kinds))
    return QPProblem(f"row {int(batch.rows_of[j])}", batch.Pfull[j].copy(), -batch.u_nom[j],
                     np.stack([batch.gx[j][keep], batch.gy[j][keep]], axis=-1),
                     batch.h[j][keep].copy(), kinds, batch.edges[j][keep], labels,
                     int(batch.modes[j]), batch.u_nom[j].copy())


class _BatchRungs:
    """The ladder's rungs (:class:`~qpformation.qp.ladder.Rungs`) on a batch: one unit per robot."""

    def __init__(self, batch: QPBatch, backend: Backend, slack_weight: float,
                 network: Network | None, problem_of: Callable[[int], QPProblem] | None):
        self.batch, self.backend, self.w = batch, backend, slack_weight
        self.network, self.problem_of = network, problem_of
        k, width = batch.h.shape
        self.keys = batch.rows_of.tolist()
        # robot names: per-robot backends name the robot in their errors
        self.names = (_names(batch, network) if getattr(backend, "solve_many", None) is None
                      else None)
        self.x = np.full((k, 2), np.nan)
        self.z = np.zeros((k, width))
        self.times = np.zeros(k)

    def solve(self, level: str, units: NDArray[np.intp]) -> NDArray[np.int8]:
        b = self.batch
        if level == "none":
            # rows before the last slot (the positivity slot in the filter's layout)
            x, z, found, times, decided = _many(self.backend, b.P, b.u_nom, b.gx, b.gy, b.h,
                                                self.keys, self.names, b.constraint_counts())
            self.x, self.z, self.times = x, z, times
            status = np.where(found, int(QPStatus.OPTIMAL), int(QPStatus.INFEASIBLE))
            status[decided] = QPStatus.DECIDED_EXACTLY
            return status.astype(np.int8)
        P = None if b.P is None else b.P[units]
        gx, gy, h = b.gx[units], b.gy[units], b.h[units]
        if level == "positivity":
            P, gx, gy, h = relax_positivity(P, gx, gy, h, b.kinds[units], self.w)
        else:
            h = relax_rates(h, b.kinds[units])
        xr, zr, fr, tr, _ = _many(self.backend, P, b.u_nom[units], gx, gy, h,
                                  [self.keys[i] for i in units], _pick(self.names, units))
        ok = units[fr]
        self.x[ok], self.z[ok] = xr[fr], zr[fr]
        self.times[units] += tr
        if level == "positivity":
            self.z[ok] = np.where(b.kinds[ok] == RowKind.POSITIVITY, 0.0, self.z[ok])
        return np.where(fr, int(QPStatus.OPTIMAL), int(QPStatus.INFEASIBLE)).astype(np.int8)

    def has_positivity(self, units: NDArray[np.intp]) -> NDArray[np.bool_]:
        return np.asarray((self.batch.kinds[units] == RowKind.POSITIVITY).any(axis=1))

    def stop(self, units: NDArray[np.intp]) -> None:
        self.x[units], self.z[units] = 0.0, 0.0

    def error(self, unit: int) -> InfeasibleQP:
        problem_of = self.problem_of
        if problem_of is None:
            b, net = self.batch, self.network
            problem_of = ((lambda i: b.problem(i, net, self.w)) if net is not None
                          else (lambda i: _unnamed_problem(b, i)))
        return problem_error(problem_of(unit))


def solve_batch(batch: QPBatch, backend: Backend, on_infeasible: str = "relax",
                slack_weight: float = 1e4, network: Network | None = None,
                problem_of: Callable[[int], QPProblem] | None = None) -> BatchSolution:
    """Solve every robot's QP of a batch, with the one relaxation ladder.

    The ladder (:func:`~qpformation.qp.ladder.climb`) with one unit per robot: the
    problems as built; for the robots left infeasible, the positivity row relaxed to a
    slack of weight ``slack_weight`` (:func:`~qpformation.qp.relax_positivity`; every
    policy but ``"none"``); for those still infeasible, under ``"relax"``, the negative
    rates relaxed to 0 (:func:`~qpformation.qp.relax_rates`: ``u = 0`` is then
    feasible); ``"stop"`` commands them zero; ``"raise"`` raises
    :class:`~qpformation.InfeasibleQP` naming the robot and its rows; ``"none"`` leaves
    them unsolved (``INFEASIBLE``, x NaN).

    Parameters
    ----------
    batch : QPBatch
    backend : Backend
        From :func:`make_backend` (robots are its ``key`` values: their network rows).
    on_infeasible : {"relax", "raise", "stop", "none"}
    slack_weight : float
        ``w`` of the positivity slack [dimensionless].
    network : Network, optional
        Names the robots and rows in errors.
    problem_of : callable, optional
        ``j -> QPProblem`` for the error of robot ``j`` (default: from ``network``).

    Returns
    -------
    BatchSolution

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.45]]))
    >>> batch = qf.qp.build_batch(net, views, gain=1.0)
    >>> solution = qf.qp.solve_batch(batch, qf.qp.make_backend("exact"))
    >>> solution.x.shape, [qf.qp.QPStatus(s).name for s in solution.status]
    ((3, 2), ['OPTIMAL', 'OPTIMAL', 'OPTIMAL'])
    """
    check_policy(on_infeasible, "solve_batch", POLICIES)
    rungs = _BatchRungs(batch, backend, slack_weight, network, problem_of)
    status = climb(rungs, batch.size, on_infeasible)
    return BatchSolution(rungs.x, rungs.z, status, rungs.times)


def _batch_of(problem: QPProblem) -> QPBatch:
    """A batch of one from a :class:`QPProblem` (its rows, then an empty slot)."""
    r = problem.rows
    width = r + 1
    gx, gy = np.zeros((1, width)), np.zeros((1, width))
    h = np.ones((1, width))
    kinds = np.full((1, width), int(RowKind.PADDING), dtype=np.int8)
    edges = np.full((1, width), -1, dtype=np.intp)
    gx[0, :r], gy[0, :r] = problem.A[:, 0], problem.A[:, 1]
    h[0, :r] = problem.b
    kinds[0, :r] = problem.kinds
    edges[0, :r] = problem.edges
    P = None if np.array_equal(problem.P, np.eye(2)) else np.asarray(problem.P)[None]
    return QPBatch(np.zeros(1, dtype=np.intp), -np.asarray(problem.q, dtype=float)[None],
                   gx, gy, h, kinds, edges, np.zeros((1, width)),
                   np.zeros((1, width), dtype=bool), np.array([problem.mode], dtype=np.int8),
                   P)


def solve_with(be: Backend, problem: QPProblem, on_infeasible: str = "relax",
               key: Any = None, build_time: float | None = None) -> QPResult:
    """Solve one problem with an existing backend object: :func:`solve_batch` on a batch of one.

    ``key`` is the persistent-solver key the backend uses for this robot.

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.45]]))
    >>> problem = qf.qp.build(net, views, "R2")
    >>> qf.qp.solve_with(qf.qp.make_backend("exact"), problem).found
    True
    """
    if not isinstance(problem, QPProblem):
        raise InvalidInputError(f"qp.solve takes a QPProblem, got {type(problem).__name__}")
    check_policy(on_infeasible, "qp.solve", POLICIES)
    batch = _batch_of(problem)
    if key is not None:
        batch = replace(batch, rows_of=np.array([key]))
    t0 = time.perf_counter()
    sol = solve_batch(batch, be, on_infeasible, problem.slack_weight,
                      problem_of=lambda j: problem)
    dt = time.perf_counter() - t0
    st = QPStatus(int(sol.status[0]))
    level = {QPStatus.RELAXED_POSITIVITY: "positivity",
             QPStatus.RELAXED_RATES: "rates"}.get(st, "none")
    solved = problem if level == "none" else relax(problem, level)
    r = problem.rows
    if st == QPStatus.INFEASIBLE:
        return QPResult(problem, solved, None, None, False, st, level, be.name,
                        problem.build_time if build_time is None else build_time, dt)
    z = sol.z[0, :r]
    if level == "positivity":
        z = z[problem.kinds != RowKind.POSITIVITY]
    return QPResult(problem, solved, sol.x[0].copy(), None if st == QPStatus.STOPPED else z,
                    st != QPStatus.STOPPED, st, level, be.name,
                    problem.build_time if build_time is None else build_time, dt)


_CACHE: dict[tuple[str, str | None], Backend] = {}


def solve(problem: QPProblem, backend: str = "exact", *, solver: str | None = None,
          on_infeasible: str = "relax", **options: Any) -> QPResult:
    """Solve one robot's QP.

    Parameters
    ----------
    problem : QPProblem
        From :func:`~qpformation.qp.build`.
    backend : str
        ``"exact"`` (default), ``"osqp"``, ``"cvxpy"``, ``"qpsolvers"``, optionally
        with ``":SOLVER"``.
    solver : str, optional
        Solver of the ``cvxpy`` / ``qpsolvers`` backends.
    on_infeasible : {"relax", "raise", "stop", "none"}
        Policy when the problem as built is infeasible (see :func:`solve_with`);
        ``"none"``: return it unsolved (``found=False``).
    **options
        Backend / solver options (a backend object is cached per name and solver when
        no options are given).

    Returns
    -------
    QPResult

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.45]]))
    >>> result = qf.qp.solve(qf.qp.build(net, views, "R2", gain=1.0), backend="exact")
    >>> result.found, result.status.name
    (True, 'OPTIMAL')
    """
    if not isinstance(problem, QPProblem):
        raise InvalidInputError(f"qp.solve takes a QPProblem, got {type(problem).__name__}")
    kind, _, suffix = backend_kind(backend)
    solver = solver if solver is not None else suffix
    if options:
        be = make_backend(kind, solver, **options)
    else:
        be = _CACHE.get((kind, solver))  # type: ignore[assignment]
        if be is None:
            be = _CACHE[(kind, solver)] = make_backend(kind, solver)
    return solve_with(be, problem, on_infeasible)
