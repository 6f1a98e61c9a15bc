"""Solvers of the team QP: OSQP set up once per team; Clarabel, cvxpy on the compact problem."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .._io import silenced
from .._signals import interrupts_held
from ..errors import InfeasibleQP, InvalidInputError, SolverError
from ..model.network import Network
from .ladder import check_policy, climb, infeasible_error
from .status import QPStatus
from .team import CentralProblem, TeamGraph, relax_central

__all__ = ["CentralSolution", "TeamSolver", "solve_central"]


FloatArray = NDArray[np.float64]


class TeamSolver(Protocol):
    """Solves a :class:`CentralProblem`: ``(u (n, 2) or None if infeasible, solve time [s])``."""

    name: str

    def solve(self, problem: CentralProblem) -> tuple[FloatArray | None, float]:
        """The optimal commands of the robots in the problem (others: ``u0``)."""
        ...


#: Largest row violation [row units] :class:`OSQPTeam` accepts from an unpolished
#: ADMM solution (the sampled filter's scale-back then restores the exact bound).
ROW_TOLERANCE = 1e-6
#: ADMM iterations of :class:`OSQPTeam`'s second, ``1e-9`` stage.
TIGHT_ITER = 4000
#: The settings :class:`OSQPTeam` uses over :data:`qpformation.qp.osqp_.DEFAULTS`.
TEAM_OSQP: dict[str, Any] = {"eps_abs": 1e-5, "eps_rel": 1e-5, "max_iter": 20000}


class OSQPTeam:
    """OSQP on one sparse problem per network, set up once and updated every step.

    The pattern holds every edge's joint row (4 entries) and its two one-robot rows
    (2 each; used by ``fault_tolerant``), every robot's positivity row (2) and every
    robot's ``N`` polygon rows (2 each), and a 2×2 block of ``P`` per robot. A step
    changes only numbers: ``q``, ``Px``, ``Ax`` and the bounds; a row that is not in
    the step's problem (an inactive edge, a robot that is not CRITICAL or in no row)
    gets ``u = +∞``. The step's active set therefore changes no structure; OSQP
    refactors its KKT matrix when ``Ax`` or the set of bounded rows changes (an
    update, not a new set-up) and warm-starts from the last step.
    The problem is set up only once per network. Settings:
    :data:`qpformation.qp.osqp_.DEFAULTS` with :data:`TEAM_OSQP` unless overridden:
    ADMM to ``1e-5``, then polishing, which solves the KKT system of the active set
    it found (residuals ~1e-16 when it succeeds). A solution is kept when its rows
    hold to :data:`ROW_TOLERANCE` (a kept solution whose polish failed is counted in
    ``unpolished``); otherwise ADMM goes on to ``1e-9`` for at most :data:`TIGHT_ITER`
    iterations (straight to ``1e-9``, ADMM
    stalled at 20,000 iterations on team problems of faulted trees that the polished
    ``1e-5`` solve settles in 300). A solve that still fails the test, or ends
    without a verdict, is reported infeasible (counted in ``stalls``): on random
    faulted trees these are problems infeasible by a few 1e-6 (a polished solution
    that misses its rows by 5e-6, Clarabel at its iteration limit), and the
    relaxation ladder's next rung settles them.
    """

    name = "osqp"

    def __init__(self, network: Network | TeamGraph, sides: int, **settings: Any):
        from . import osqp_  # the wrapper of OSQP, imported when used


        self._osqp = osqp_
        self.settings = {**osqp_.DEFAULTS, **TEAM_OSQP, **settings}
        self.network = network
        self.sides = int(sides)
        self.setups = 0
        self.stalls = 0
        self.unpolished = 0
        n, m, N = network.n, network.m, self.sides
        self.n, self.m = n, m
        src, tgt = network.source, network.target
        er = np.repeat(np.arange(m), 4)
        ec = np.stack([2 * src, 2 * src + 1, 2 * tgt, 2 * tgt + 1], axis=1).ravel()
        # one-robot rows of every edge: source's (m..2m), target's (2m..3m)
        osr = m + np.repeat(np.arange(m), 2)
        osc = np.stack([2 * src, 2 * src + 1], axis=1).ravel()
        otr = 2 * m + np.repeat(np.arange(m), 2)
        otc = np.stack([2 * tgt, 2 * tgt + 1], axis=1).ravel()
        pr = 3 * m + np.repeat(np.arange(n), 2)
        pc = np.stack([2 * np.arange(n), 2 * np.arange(n) + 1], axis=1).ravel()
        sr = 3 * m + n + np.repeat(np.arange(n * N), 2)
        sc = np.broadcast_to(pc.reshape(n, 1, 2), (n, N, 2)).ravel()
        rows = np.concatenate([er, osr, otr, pr, sr])
        cols = np.concatenate([ec, osc, otc, pc, sc])
        self.nrows = 3 * m + n + n * N
        tag = sp.csc_matrix((np.arange(1, len(rows) + 1, dtype=float), (rows, cols)),
                            shape=(self.nrows, 2 * n))
        self._perm_A = np.asarray(tag.data, dtype=np.intp) - 1
        self._A_pattern = tag
        pi = np.stack([2 * np.arange(n), 2 * np.arange(n), 2 * np.arange(n) + 1],
                      axis=1).ravel()
        pj = np.stack([2 * np.arange(n), 2 * np.arange(n) + 1, 2 * np.arange(n) + 1],
                      axis=1).ravel()
        ptag = sp.csc_matrix((np.arange(1, 3 * n + 1, dtype=float), (pi, pj)),
                             shape=(2 * n, 2 * n))
        self._perm_P = np.asarray(ptag.data, dtype=np.intp) - 1
        ptag.data = np.tile([1.0, 0.0, 1.0], n)[self._perm_P]      # explicit zeros kept
        self._P_pattern = ptag
        self._solver: Any = self._setup()          # bad settings are named here

    def _setup(self, retry: bool = False) -> Any:
        import osqp

        settings = self.settings
        if retry:
            settings = {**settings, "scaling": 0 if settings.get("scaling", 10) else 10}
        s = osqp.OSQP()
        try:
            s.setup(self._P_pattern, np.zeros(2 * self.n), self._A_pattern,
                    np.full(self.nrows, -np.inf), np.full(self.nrows, np.inf), **settings)
        except (ValueError, TypeError) as exc:
            raise InvalidInputError(f"OSQP rejected the settings {settings}: {exc}") from exc
        self.setups += 1
        return s

    def _data(self, pr: CentralProblem) -> tuple[FloatArray, FloatArray, FloatArray,
                                                  FloatArray]:
        n, m = self.n, self.m
        normals, off = pr.polygon()
        Acoo = np.concatenate([np.concatenate([pr.grad_source, pr.grad_target], axis=1).ravel(),
                               pr.grad_source.ravel(), pr.grad_target.ravel(),
                               pr.pos_a.ravel(), normals.ravel()])
        u = np.full(self.nrows, np.inf)
        u[:m] = np.where(pr.row_on, pr.b, np.inf)
        u[m:2 * m] = np.where(pr.single_on[:, 0], pr.single_b[:, 0], np.inf)
        u[2 * m:3 * m] = np.where(pr.single_on[:, 1], pr.single_b[:, 1], np.inf)
        if pr.relaxed == "none":
            u[3 * m:3 * m + n] = np.where(pr.pos_on, 0.0, np.inf)
        u[3 * m + n:] = np.repeat(np.where(pr.in_qp, off, np.inf), self.sides)     # (n,) each
        a = pr.pos_a
        w = np.where(pr.pos_on & (pr.relaxed != "none"), pr.slack_weight, 0.0)
        Pcoo = np.stack([1.0 + w * a[:, 0] ** 2, w * a[:, 0] * a[:, 1], 1.0 + w * a[:, 1] ** 2],
                        axis=1).ravel()
        q = -pr.u0.ravel()
        return Acoo[self._perm_A], Pcoo[self._perm_P], q, u

    def solve(self, problem: CentralProblem) -> tuple[FloatArray | None, float]:
        """Update the numbers, solve (warm-started); ``None`` when primal infeasible.

        Stages: ADMM to ``TEAM_OSQP``'s tolerance and polishing, accepted when its
        rows hold to :data:`ROW_TOLERANCE` (or, no active row found, ``ū`` itself keeps
        every row); otherwise ADMM goes on to ``1e-9`` from there, accepted on the same
        test; a solve that still fails it, or ends without a verdict, is reported
        infeasible (``stalls``) so that the relaxation ladder goes on.
        """
        if problem.speed != "polygon":
            raise InvalidInputError(
                "backend 'osqp' solves QPs only; speed='disc' is a second-order cone "
                "program: use backend='clarabel' or 'cvxpy', or speed='polygon'")
        import osqp

        t0 = time.perf_counter()
        Ax, Px, q, u = self._data(problem)
        infeasible = {osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
                      osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE}
        s = self._solver
        try:
            s.update(q=q, u=u, Px=Px, Ax=Ax)
            with silenced(), interrupts_held():
                res = s.solve(raise_error=False)
            st = res.info.status_val
            if st == osqp.SolverStatus.OSQP_SIGINT:
                raise KeyboardInterrupt  # OSQP's handler took a Ctrl-C: it is the caller's
            if st in infeasible:
                return None, time.perf_counter() - t0
            if st == osqp.SolverStatus.OSQP_SOLVED:
                if res.info.status_polish == 2 and problem.relaxed == "none" and (
                        problem.violation(problem.u0) <= 1e-12):   # no row binds: ū
                    return problem.u0.copy(), time.perf_counter() - t0
                x = self._out(problem, res.x)
                if problem.violation(x) <= ROW_TOLERANCE:
                    self.unpolished += int(res.info.status_polish != 1)
                    return x, time.perf_counter() - t0
            s.update_settings(eps_abs=1e-9, eps_rel=1e-9, max_iter=TIGHT_ITER)
            try:
                with silenced(), interrupts_held():
                    res = s.solve(raise_error=False)
                if res.info.status_val == osqp.SolverStatus.OSQP_SIGINT:
                    raise KeyboardInterrupt
            finally:
                s.update_settings(eps_abs=self.settings["eps_abs"],
                                  eps_rel=self.settings["eps_rel"],
                                  max_iter=self.settings["max_iter"])
        except Exception as exc:
            raise SolverError(f"OSQP failed on the team QP: {exc}") from exc
        st = res.info.status_val
        if st == osqp.SolverStatus.OSQP_SOLVED:
            x = self._out(problem, res.x)
            if problem.violation(x) <= ROW_TOLERANCE:
                return x, time.perf_counter() - t0
        if st not in infeasible:
            self.stalls += 1           # no verdict, or rows it cannot hold: nearly infeasible
        return None, time.perf_counter() - t0

    def _out(self, problem: CentralProblem, xr: Any) -> FloatArray:
        x = np.array(xr).reshape(self.n, 2)
        x[~problem.in_qp] = problem.u0[~problem.in_qp]
        return x


class ClarabelTeam:
    """Clarabel's own API on the step's compact problem (set up each step; a cone solver).

    Takes ``speed="disc"`` as second-order cones. Settings: ``verbose=False`` and
    tolerances ``1e-10`` unless overridden.
    """

    name = "clarabel"

    def __init__(self, **settings: Any):
        import clarabel

        self._clarabel = clarabel
        base = {"verbose": False, "tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10,
                "tol_feas": 1e-10}
        self.settings = {**base, **settings}

    def solve(self, problem: CentralProblem) -> tuple[FloatArray | None, float]:
        """Solve the compact problem; ``None`` when primal infeasible."""
        cl = self._clarabel
        t0 = time.perf_counter()
        robots, q, A, b, P, _ = problem.compact()
        k = len(robots)
        cones = [cl.NonnegativeConeT(A.shape[0])] if A.shape[0] else []
        if problem.speed == "disc" and k:
            # ‖u_i‖ ≤ v  ⇔  (v, u_i) ∈ SOC(3):  s = b − A x  with rows (0; −I) and b = (v; 0)
            r = np.arange(3 * k)
            rr = np.stack([3 * np.arange(k) + 1, 3 * np.arange(k) + 2], axis=1).ravel()
            C = sp.csc_matrix((-np.ones(2 * k), (rr, np.arange(2 * k))), shape=(3 * k, 2 * k))
            bc = np.where(r % 3 == 0, np.repeat(problem.vmax[robots], 3), 0.0)
            A = sp.vstack([A, C]).tocsc()
            b = np.concatenate([b, bc])
            cones += [cl.SecondOrderConeT(3)] * k
        settings = cl.DefaultSettings()
        for key, val in self.settings.items():
            if not hasattr(settings, key):
                raise InvalidInputError(f"clarabel has no setting {key!r}")
            setattr(settings, key, val)
        try:
            solver = cl.DefaultSolver(sp.triu(P).tocsc(), q, A.tocsc(), b, cones, settings)
            sol = solver.solve()
        except Exception as exc:
            raise SolverError(f"Clarabel failed on the team QP: {exc}") from exc
        status = str(sol.status)
        x = problem.u0.copy()
        if status in ("Solved", "AlmostSolved"):
            x[robots] = np.asarray(sol.x).reshape(k, 2)
            return x, time.perf_counter() - t0
        if "Infeasible" in status and "Dual" not in status:
            return None, time.perf_counter() - t0
        raise SolverError(f"Clarabel did not solve the team QP: status {status}")


class CvxpyTeam:
    """cvxpy on the step's compact problem (a reference; formulated each step).

    Takes ``speed="disc"``. ``solver`` default ``"CLARABEL"``.
    """

    name = "cvxpy"

    def __init__(self, solver: str | None = None, **options: Any):
        import cvxpy

        self._cp = cvxpy
        self.solver = solver or "CLARABEL"
        self.options = options

    def solve(self, problem: CentralProblem) -> tuple[FloatArray | None, float]:
        """Formulate and solve; ``None`` when infeasible."""
        cp = self._cp
        t0 = time.perf_counter()
        robots, q, A, b, P, _ = problem.compact()
        k = len(robots)
        xv = cp.Variable(2 * k)
        cons = [A @ xv <= b] if A.shape[0] else []
        if problem.speed == "disc" and k:
            cons.append(cp.norm(cp.reshape(xv, (k, 2), order="C"), axis=1)
                        <= problem.vmax[robots])
        obj = 0.5 * cp.quad_form(xv, cp.psd_wrap(P)) + q @ xv
        prob = cp.Problem(cp.Minimize(obj), cons)
        try:
            prob.solve(solver=self.solver, **self.options)
        except cp.error.SolverError as exc:
            raise SolverError(f"cvxpy ({self.solver}) failed on the team QP: {exc}") from exc
        x = problem.u0.copy()
        if prob.status in ("optimal", "optimal_inaccurate"):
            x[robots] = np.asarray(xv.value).reshape(k, 2)
            return x, time.perf_counter() - t0
        if prob.status in ("infeasible", "infeasible_inaccurate"):
            return None, time.perf_counter() - t0
        raise SolverError(f"cvxpy ({self.solver}) did not solve the team QP: "
                          f"status {prob.status}")


@dataclass(frozen=True)
class CentralSolution:
    """What :func:`solve_central` found.

    Attributes
    ----------
    u : ndarray (n, 2)
        Commands [m/s]: the optimum for robots in the problem (0 when stopped), ``ū``
        for the others.
    status : QPStatus
        ``SKIPPED`` (no row), ``OPTIMAL``, ``RELAXED_POSITIVITY``, ``RELAXED_RATES``
        or ``STOPPED``.
    solved : CentralProblem
        The problem actually solved (the one built, or its relaxation).
    solve_time : float
        Wall time of every attempt [s].
    """

    u: FloatArray
    status: QPStatus
    solved: CentralProblem
    solve_time: float


class _TeamRungs:
    """The ladder's rungs (:class:`~qpformation.qp.ladder.Rungs`) on a team QP: one unit."""

    def __init__(self, problem: CentralProblem, solver: TeamSolver,
                 network: Network | TeamGraph | None):
        self.problem, self.solver, self.network = problem, solver, network
        self.u = problem.u0.copy()
        self.solved = problem
        self.total = 0.0

    def solve(self, level: str, units: NDArray[np.intp]) -> NDArray[np.int8]:
        pr = self.problem if level == "none" else relax_central(self.problem, level)
        x, t = self.solver.solve(pr)
        self.total += t
        self.solved = pr
        if x is None:
            return np.array([int(QPStatus.INFEASIBLE)], dtype=np.int8)
        self.u = x
        return np.array([int(QPStatus.OPTIMAL)], dtype=np.int8)

    def has_positivity(self, units: NDArray[np.intp]) -> NDArray[np.bool_]:
        return np.array([bool(self.problem.pos_on.any())])

    def stop(self, units: NDArray[np.intp]) -> None:
        self.u = self.problem.u0.copy()
        self.u[self.problem.in_qp] = 0.0
        if self.solved is self.problem:
            self.solved = relax_central(self.problem, "positivity")

    def error(self, unit: int) -> InfeasibleQP:
        pr = self.problem
        labels = pr.labels(self.network) if self.network is not None else tuple(
            f"edge {int(e)}" for e in np.flatnonzero(pr.row_on))
        return infeasible_error("the team QP", "", labels, pr.b[pr.row_on])


def solve_central(problem: CentralProblem, solver: TeamSolver, on_infeasible: str = "relax",
                  network: Network | TeamGraph | None = None) -> CentralSolution:
    """Solve the team QP with the one relaxation ladder (:func:`~qpformation.qp.ladder.climb`).

    One unit, the team: as built; if infeasible, the positivity rows become a penalty of
    weight ``slack_weight``; if still infeasible: ``"relax"`` raises every negative
    ``b_c`` to 0 (``u = 0`` is then feasible; should the solver still find nothing, the
    robots in the problem are commanded zero, ``STOPPED``), ``"stop"`` commands zero to
    every robot in the problem, ``"raise"`` raises :class:`~qpformation.InfeasibleQP`
    naming the rows.
    """
    check_policy(on_infeasible, "solve_central")
    if not problem.in_qp.any():
        return CentralSolution(problem.u0.copy(), QPStatus.SKIPPED, problem, 0.0)
    rungs = _TeamRungs(problem, solver, network)
    status = QPStatus(int(climb(rungs, 1, on_infeasible)[0]))
    return CentralSolution(rungs.u, status, rungs.solved, rungs.total)
