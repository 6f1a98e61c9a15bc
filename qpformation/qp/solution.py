"""The result of solving one robot's QP, with its residual checkers."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .problem import QPProblem
from .status import QPStatus

__all__ = ["QPResult"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class QPResult:
    """What a backend found for one :class:`~qpformation.qp.QPProblem`.

    Attributes
    ----------
    problem : QPProblem
        The problem as built.
    solved : QPProblem
        The problem actually solved (``problem`` itself, or its relaxation).
    x : ndarray (2,) or None
        The command ``u*`` [m/s] (zero when stopped, None when not found).
    z : ndarray (r,) or None
        Duals ``λ ≥ 0`` of the rows of ``solved`` [(m/s) / row units].
    found : bool
        Whether a solution of ``solved`` was found.
    status : QPStatus
        ``OPTIMAL``, ``RELAXED_POSITIVITY``, ``RELAXED_RATES``, ``STOPPED`` or
        ``INFEASIBLE``.
    relaxed : str
        ``"none"``, ``"positivity"`` or ``"rates"``.
    backend : str
        The backend's name.
    build_time, solve_time : float
        Wall time [s] of building the problem (when known, else 0) and of solving it
        (all attempts).

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.45]]))
    >>> result = qf.qp.solve(qf.qp.build(net, views, "R2", gain=1.0), backend="osqp")
    >>> result.found, result.x.shape
    (True, (2,))
    """

    problem: QPProblem
    solved: QPProblem
    x: FloatArray | None
    z: FloatArray | None
    found: bool
    status: QPStatus
    relaxed: str
    backend: str
    build_time: float = 0.0
    solve_time: float = 0.0

    def primal_residual(self) -> float:
        """``max(A x − b)₊`` on ``solved`` [row units]."""
        if self.x is None or self.solved.rows == 0:
            return 0.0 if self.x is not None else np.inf
        return float(max(0.0, np.max(self.solved.A @ self.x - self.solved.b)))

    def dual_residual(self) -> float:
        """``‖P x + q + Aᵀ z‖∞`` on ``solved`` [m/s]."""
        if self.x is None:
            return np.inf
        r = self.solved.P @ self.x + self.solved.q
        if self.solved.rows and self.z is not None:
            r = r + self.solved.A.T @ self.z
        return float(np.max(np.abs(r)))

    def complementarity(self) -> float:
        """``max |z_i (A x − b)_i|`` and ``max(−z)₊`` (dual feasibility), whichever is larger."""
        if self.x is None:
            return np.inf
        if self.solved.rows == 0 or self.z is None:
            return 0.0
        slack = self.solved.A @ self.x - self.solved.b
        return float(max(np.max(np.abs(self.z * slack)), max(0.0, -float(np.min(self.z)))))

    def kkt_residual(self) -> float:
        """The largest of the primal, dual and complementarity residuals."""
        return max(self.primal_residual(), self.dual_residual(), self.complementarity())
