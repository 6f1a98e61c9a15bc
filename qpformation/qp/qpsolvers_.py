"""The qpsolvers backend: any solver qpsolvers has installed (``daqp`` by default).

Solver keyword arguments pass through to qpsolvers untouched. ProxQP is refused
(:data:`REFUSED`): on 2,000 random feasible instances shaped like the filter's
(``tests/qp_problems.py``), proxsuite 0.8 through qpsolvers returned optima up to 0.58
away from the exact ones, reported as solved, on 1,462 of them with its defaults; with
``eps_abs = 1e-10, eps_rel = 0`` still up to 5.3e-5 (179 instances beyond 1e-6); with
``eps_abs = 1e-12, eps_rel = 0, max_iter = 1e5`` the optima it returned were within
6.5e-7 but 14 feasible instances came back unsolved, which the filter would take for
infeasibility. Use ``daqp`` (default), ``clarabel``, ``osqp`` or ``highs``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import qpsolvers
from numpy.typing import NDArray

from ..errors import BackendNotAvailable, InvalidInputError, SolverError
from .status import QPStatus

__all__ = ["QPSolversBackend", "REFUSED"]

FloatArray = NDArray[np.float64]

#: Solvers this backend refuses, with the reason.
REFUSED = {
    "proxqp": "ProxQP (proxsuite 0.8) is refused: on random 2-variable instances of the "
              "filter it returned optima up to 0.58 away from the exact ones while "
              "reporting them solved (5.3e-5 with eps_abs=1e-10), and with eps_abs=1e-12 "
              "it left feasible problems unsolved; use 'daqp', 'clarabel' or 'osqp'",
}


class QPSolversBackend:
    """qpsolvers' ``solve_problem`` with one named solver.

    Parameters
    ----------
    solver : str
        A name in ``qpsolvers.available_solvers`` (default ``"daqp"``).
    **options
        Solver keyword arguments, passed through.
    """

    name = "qpsolvers"

    def __init__(self, solver: str | None = None, **options: Any):
        solver = "daqp" if solver is None else str(solver).lower()
        if solver in REFUSED:
            raise InvalidInputError(f"qpsolvers solver {solver!r}: {REFUSED[solver]}")
        if solver not in qpsolvers.available_solvers:
            raise BackendNotAvailable(
                f"qpsolvers solver {solver!r} is not installed; installed: "
                f"{sorted(qpsolvers.available_solvers)}")
        self.solver = solver
        self.options = options
        self.name = f"qpsolvers:{solver}"
        # hand sparse-only solvers sparse matrices (no conversion warning per call)
        self._sparse = solver not in qpsolvers.dense_solvers

    def solve(self, P: FloatArray, q: FloatArray, A: FloatArray, b: FloatArray,
              key: Any = None) -> tuple[FloatArray | None, FloatArray | None, QPStatus]:
        """Solve ``min ½uᵀPu + qᵀu, A u ≤ b``; status ``OPTIMAL`` or ``INFEASIBLE``."""
        G, h = (A, b) if len(b) else (None, None)
        if self._sparse:
            import scipy.sparse as sp

            P = sp.csc_matrix(P)
            G = None if G is None else sp.csc_matrix(G)
        prob = qpsolvers.Problem(P, q, G, h)
        try:
            sol = qpsolvers.solve_problem(prob, solver=self.solver, **self.options)
        except Exception as exc:
            raise SolverError(f"qpsolvers/{self.solver} failed on problem {key!r}: {exc}"
                              ) from exc
        if not sol.found or sol.x is None:
            return None, None, QPStatus.INFEASIBLE
        z = np.zeros(len(b)) if sol.z is None else np.maximum(np.asarray(sol.z), 0.0)
        return np.asarray(sol.x, dtype=float), z, QPStatus.OPTIMAL
