"""The cvxpy backend: one parametrised (DPP) problem per number of rows, re-solved.

The problem ``min ½‖u‖² + qᵀu + ½(cᵀu)²  s.t.  A u ≤ b`` has parameters ``q``, ``c``,
``A``, ``b`` (``P = I + c cᵀ``: ``c = 0`` for the filter's QP, ``c = √w â_φ`` once the
positivity row is relaxed, :func:`~qpformation.qp.relax`). It is built once for each
number of rows, ``problem.is_dpp()`` is asserted, and every solve only sets the
parameters. The solver is selectable (default ``CLARABEL``); solver options pass
through. Other Hessians are not supported by this backend (a :class:`SolverError`).

Clarabel at these tight tolerances now and then stops short ("insufficient
progress"; seen once in the agreement tests, after a re-solve that reused the
previous solver object), which cvxpy reports as a solver error: such a solve is
repeated with ``warm_start=False`` and then, with the default tolerances of this
backend, at 1e-10 before a :class:`SolverError` is raised.
"""

from __future__ import annotations

import warnings
from typing import Any

import cvxpy as cp
import numpy as np
from numpy.typing import NDArray

from ..errors import BackendNotAvailable, QPFormationWarning, SolverError
from .status import QPStatus

__all__ = ["CvxpyBackend"]

FloatArray = NDArray[np.float64]

_OK = {cp.OPTIMAL}
_INFEASIBLE = {cp.INFEASIBLE, cp.INFEASIBLE_INACCURATE}
#: Tolerances this backend sets for Clarabel unless the caller gives others.
#: (with 1e-10 one random instance ended 1.7e-6 from the exact optimum: a complementarity
#: gap ε allows an error of about √ε in u.)
CLARABEL_DEFAULTS: dict[str, Any] = {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12,
                                     "tol_feas": 1e-12, "tol_ktratio": 1e-10}
_CLARABEL_FALLBACK: dict[str, Any] = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10,
                                      "tol_feas": 1e-10, "tol_ktratio": 1e-8}


class ParametrizedQP:
    def __init__(self, rows: int):
        self.u = cp.Variable(2)
        self.q = cp.Parameter(2)
        self.c = cp.Parameter(2)
        obj = 0.5 * cp.sum_squares(self.u) + self.q @ self.u + 0.5 * cp.square(self.c @ self.u)
        cons = []
        if rows:
            self.A = cp.Parameter((rows, 2))
            self.b = cp.Parameter(rows)
            cons = [self.A @ self.u <= self.b]
        self.cons = cons
        self.problem = cp.Problem(cp.Minimize(obj), cons)
        assert self.problem.is_dpp(), "the filter's cvxpy problem must be DPP"


class CvxpyBackend:
    """cvxpy with one DPP problem per number of rows.

    Parameters
    ----------
    solver : str, optional
        A cvxpy solver name (``"CLARABEL"``, ``"OSQP"``, ``"DAQP"``...), default
        ``"CLARABEL"`` (with tight tolerances, :data:`CLARABEL_DEFAULTS`).
    **options
        Solver options, passed to ``problem.solve``.
    """

    name = "cvxpy"

    def __init__(self, solver: str | None = None, **options: Any):
        solver = "CLARABEL" if solver is None else str(solver).upper()
        if solver not in cp.installed_solvers():
            raise BackendNotAvailable(f"cvxpy solver {solver!r} is not installed; "
                                      f"installed: {cp.installed_solvers()}")
        self.solver = solver
        self.options = {**CLARABEL_DEFAULTS, **options} if solver == "CLARABEL" else options
        self.name = f"cvxpy:{solver}"
        self._problems: dict[int, ParametrizedQP] = {}
        # a failed solve is repeated cold (no reuse of the solver object), then, for
        # Clarabel with this backend's tolerances, at 1e-10
        self._attempts = [self.options, {**self.options, "warm_start": False}]
        if solver == "CLARABEL" and not options:
            self._attempts.append({**_CLARABEL_FALLBACK, "warm_start": False})

    def solve(self, P: FloatArray, q: FloatArray, A: FloatArray, b: FloatArray,
              key: Any = None) -> tuple[FloatArray | None, FloatArray | None, QPStatus]:
        """Solve ``min ½uᵀPu + qᵀu, A u ≤ b``; status ``OPTIMAL`` or ``INFEASIBLE``."""
        r = len(b)
        M = np.asarray(P, dtype=float) - np.eye(2)
        w, V = np.linalg.eigh(M)
        if w[0] < -1e-9 * max(1.0, abs(w[1])) or w[0] > 1e-9 * max(1.0, abs(w[1])):
            raise SolverError("the cvxpy backend takes Hessians I + c cᵀ only, got "
                              f"{np.asarray(P).tolist()}")
        c = V[:, 1] * np.sqrt(max(w[1], 0.0))
        prm = self._problems.get(r)
        if prm is None:
            prm = self._problems[r] = ParametrizedQP(r)
        prm.q.value = np.asarray(q, dtype=float)
        prm.c.value = c
        if r:
            prm.A.value = np.asarray(A, dtype=float)
            prm.b.value = np.asarray(b, dtype=float)
        st = None
        for opts in self._attempts:
            try:
                with warnings.catch_warnings():
                    # an inaccurate verdict is not taken while an attempt is left: the
                    # next one solves again (cold, then at tighter tolerances)
                    warnings.filterwarnings("ignore", message="Solution may be inaccurate")
                    prm.problem.solve(solver=self.solver, **opts)
            except cp.error.SolverError as exc:
                err: Exception = exc
                continue
            st = prm.problem.status
            if st in _OK or st == cp.INFEASIBLE:
                break
        if st is None:
            raise SolverError(f"cvxpy/{self.solver} failed on problem {key!r}: {err}") from err
        if st == cp.INFEASIBLE_INACCURATE:
            warnings.warn(f"cvxpy/{self.solver}: problem {key!r} taken as infeasible on an "
                          f"inaccurate verdict after {len(self._attempts)} attempts",
                          QPFormationWarning, stacklevel=2)
        if st in _OK:
            z = np.maximum(np.asarray(prm.cons[0].dual_value, dtype=float), 0.0) if r \
                else np.zeros(0)
            return np.asarray(prm.u.value, dtype=float), z, QPStatus.OPTIMAL
        if st in _INFEASIBLE:
            return None, None, QPStatus.INFEASIBLE
        raise SolverError(f"cvxpy/{self.solver} did not solve problem {key!r}: status {st!r}")
