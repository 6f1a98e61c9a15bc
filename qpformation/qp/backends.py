"""The backend registry and the one entry point, :func:`solve`.

A backend is named ``"exact"``, ``"osqp"``, ``"cvxpy"`` or ``"qpsolvers"``, with an
optional solver after a colon (``"cvxpy:OSQP"``, ``"qpsolvers:daqp"``). Each lives in
its own module, imported only when asked for; one that cannot be imported raises
:class:`~qpformation.BackendNotAvailable`.
"""

from __future__ import annotations

import importlib
import time
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..errors import BackendNotAvailable, InfeasibleQP, InvalidInputError, SolverError
from .problem import QPProblem, relax
from .solution import QPResult

__all__ = ["Backend", "available_backends", "make_backend", "solve"]

FloatArray = NDArray[np.float64]

_MODULES = {"exact": ("exact", "ExactBackend"), "osqp": ("osqp_", "OSQPBackend"),
            "cvxpy": ("cvxpy_", "CvxpyBackend"), "qpsolvers": ("qpsolvers_", "QPSolversBackend")}
_TAKES_SOLVER = ("cvxpy", "qpsolvers")
POLICIES = ("relax", "raise", "stop", "none")


class Backend(Protocol):
    """A QP backend: solves ``min ½uᵀPu + qᵀu  s.t.  A u ≤ b`` for one robot."""

    name: str

    def solve(self, P: FloatArray, q: FloatArray, A: FloatArray, b: FloatArray,
              key: Any = None) -> tuple[FloatArray | None, FloatArray | None, str]:
        """Return ``(x, z, status)``, status ``"optimal"`` or ``"infeasible"``.

        ``key`` names the robot whose persistent solver objects (if any) to use.
        """
        ...


def _split(backend: str) -> tuple[str, str | None]:
    if not isinstance(backend, str):
        raise InvalidInputError(f"backend must be a name, got {backend!r}")
    kind, _, solver = backend.partition(":")
    if kind not in _MODULES:
        raise InvalidInputError(f"unknown QP backend {backend!r}; known: {sorted(_MODULES)}")
    return kind, solver or None


def make_backend(backend: str, solver: str | None = None, **options: Any) -> Backend:
    """A fresh backend object (with its own persistent solvers).

    Parameters
    ----------
    backend : str
        ``"exact"``, ``"osqp"``, ``"cvxpy"``, ``"qpsolvers"``, optionally ``":SOLVER"``.
    solver : str, optional
        The solver of ``cvxpy`` / ``qpsolvers`` (overrides a ``":SOLVER"`` suffix).
    **options
        Backend / solver options, passed through.

    Raises
    ------
    BackendNotAvailable
        The backend's package (or the solver) is not installed.
    """
    kind, suffix = _split(backend)
    solver = solver if solver is not None else suffix
    if solver is not None and kind not in _TAKES_SOLVER:
        raise InvalidInputError(f"QP backend {kind!r} takes no solver, got {solver!r}")
    mod, cls = _MODULES[kind]
    try:
        module = importlib.import_module(f"qpformation.qp.{mod}")
    except ImportError as exc:
        raise BackendNotAvailable(f"QP backend {kind!r} is not available: {exc}; install "
                                  "it with `pip install qpformation[solvers]`") from exc
    factory = getattr(module, cls)
    if kind in _TAKES_SOLVER:
        return factory(solver, **options)  # type: ignore[no-any-return]
    return factory(**options)  # type: ignore[no-any-return]


def available_backends(solvers: bool = False) -> list[str]:
    """The installed backends.

    Parameters
    ----------
    solvers : bool
        Also list ``"cvxpy:SOLVER"`` and ``"qpsolvers:SOLVER"`` for every QP solver
        those packages have installed (refused ones left out).
    """
    out = []
    for kind, (mod, _) in _MODULES.items():
        try:
            module = importlib.import_module(f"qpformation.qp.{mod}")
        except ImportError:
            continue
        out.append(kind)
        if solvers and kind == "qpsolvers":
            import qpsolvers
            out += [f"qpsolvers:{s}" for s in sorted(qpsolvers.available_solvers)
                    if s not in module.REFUSED]
        if solvers and kind == "cvxpy":
            import cvxpy as cp
            qp_solvers = {"CLARABEL", "OSQP", "DAQP", "PIQP", "PROXQP", "GUROBI", "MOSEK"}
            out += [f"cvxpy:{s}" for s in cp.installed_solvers() if s in qp_solvers]
    return out


def _attempt(be: Backend, prob: QPProblem, key: Any
             ) -> tuple[FloatArray | None, FloatArray | None, str]:
    try:
        return be.solve(prob.P, prob.q, prob.A, prob.b, key=key)
    except (SolverError, InvalidInputError):
        raise
    except Exception as exc:  # a backend's own exception, wrapped and chained
        raise SolverError(f"backend {be.name!r} failed on robot {prob.robot!r}: {exc}"
                          ) from exc


def solve_with(be: Backend, problem: QPProblem, on_infeasible: str = "relax",
               key: Any = None, build_time: float | None = None) -> QPResult:
    """Solve with an existing backend object, applying the infeasibility policy.

    The order is: the problem as built; then the positivity row relaxed (a slack,
    every policy but ``"none"``); then, under ``"relax"``, the rates relaxed
    (always feasible). ``"raise"`` raises :class:`~qpformation.InfeasibleQP` naming
    the robot and its rows; ``"stop"`` returns ``x = 0`` with status ``"stopped"``.
    """
    if on_infeasible not in POLICIES:
        raise InvalidInputError(f"on_infeasible must be one of {POLICIES}, got {on_infeasible!r}")
    if build_time is None:
        build_time = problem.build_time
    t0 = time.perf_counter()
    x, z, st = _attempt(be, problem, key)
    solved = problem
    if st != "optimal" and on_infeasible != "none":
        solved = relax(problem, "positivity")
        if solved.rows != problem.rows:
            x, z, st = _attempt(be, solved, key)
        if st != "optimal" and on_infeasible == "relax":
            solved = relax(problem, "rates")
            x, z, st = _attempt(be, solved, key)
    dt = time.perf_counter() - t0
    if st == "optimal":
        status = "optimal" if solved.relaxed == "none" else "relaxed"
        return QPResult(problem, solved, x, z, True, status, solved.relaxed, be.name,
                        build_time, dt)
    if on_infeasible == "raise":
        rows = problem.row_labels(problem.kinds != 1)
        raise InfeasibleQP(f"robot {problem.robot!r}: its QP is infeasible even with the "
                           f"positivity row relaxed; hard rows {list(rows)} with b = "
                           f"{problem.b[problem.kinds != 1].round(6).tolist()}",
                           robot=problem.robot, rows=rows)
    if on_infeasible == "stop":
        return QPResult(problem, solved, np.zeros(2), None, False, "stopped", solved.relaxed,
                        be.name, build_time, dt)
    return QPResult(problem, solved, None, None, False, "infeasible", solved.relaxed, be.name,
                    build_time, dt)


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
    """
    if not isinstance(problem, QPProblem):
        raise InvalidInputError(f"qp.solve takes a QPProblem, got {type(problem).__name__}")
    kind, suffix = _split(backend)
    solver = solver if solver is not None else suffix
    if options:
        be = make_backend(kind, solver, **options)
    else:
        be = _CACHE.get((kind, solver))  # type: ignore[assignment]
        if be is None:
            be = _CACHE[(kind, solver)] = make_backend(kind, solver)
    return solve_with(be, problem, on_infeasible)
