"""The per-robot QP safety filter (DESIGN §4), on the same protocol as the closed-form law.

Every robot, every step, from its own view only, solves

.. math::
    \\min_u \\tfrac12\\|u - u_{nom}\\|^2 \\quad\\text{s.t.}\\quad
    \\nabla g_c\\cdot u \\le b_c \\;(c\\text{ active}),\\quad
    \\nabla\\phi\\cdot u \\le 0 \\;(\\text{CRITICAL, eq. 6}),\\quad
    |u_x|,|u_y| \\le v_{max},

with ``u_nom`` the SAFE law (eq. 3). With one active constraint and no box its optimum
is ``u_nom − λ∇g``, the CRITICAL law (eq. 5) with ``α* = λ/k``; with none it is the
SAFE law. See :mod:`qpformation.qp.problem` for the rows and the relaxation.

**UNSAFE robots** keep ``u_nom`` = the SAFE law as the nominal, with their safety rows
hard and the recovery rate ``b_c = −κ g_c`` (and no positivity row: eq. 4 ignores
``φ``). The paper's eq. 4 as nominal would drive the robot along ``−Σ∇g`` even where
that is not needed, and far (``k‖∇g‖`` ≈ 3 m/s before the box); the SAFE nominal
keeps the filter minimal: the robot does only what it takes to bring ``g`` back at
rate ``κ`` while still following its potential as far as the rows allow. (With the
default static rows a robot that starts safe never enters UNSAFE: the rows keep
``ġ ≤ 0`` once a constraint is active, which is what the §VI experiment needs.)
"""

from __future__ import annotations

import time
from contextlib import nullcontext
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import InfeasibleQP, InvalidInputError, SolverError
from ..modes import Mode
from ..qp.backends import POLICIES, Backend, make_backend
from ..qp.exact import solve_batch, solve_box_xy
from ..qp.problem import (
    _EPS_GRAD,
    ROW_CONSTRAINT,
    ROW_POSITIVITY,
    FilterOptions,
    QPBatch,
    TeamTerms,
    assemble,
    team_terms,
)
from ..scenario import Network
from .base import ControlOutput, Views
from .registry import register_controller

__all__ = ["QP_OPTIMAL", "QP_RELAXED_POSITIVITY", "QP_RELAXED_RATES", "QP_SKIPPED",
           "QP_STOPPED", "QPSafetyFilter"]

FloatArray = NDArray[np.float64]

_CRITICAL = int(Mode.CRITICAL)   # a plain int: comparing an array with an IntEnum is slow

#: ``info["status"]``: no active constraint; ``u`` = box-clipped SAFE law, no solver call.
QP_SKIPPED = 0
#: ``info["status"]``: the QP as built was solved.
QP_OPTIMAL = 1
#: ``info["status"]``: infeasible as built; solved with the positivity row relaxed.
QP_RELAXED_POSITIVITY = 2
#: ``info["status"]``: also the negative rates relaxed to 0 (``on_infeasible="relax"``).
QP_RELAXED_RATES = 3
#: ``info["status"]``: infeasible; the robot was commanded zero (``on_infeasible="stop"``).
QP_STOPPED = 4


class QPSafetyFilter:
    """The QP safety filter: one small QP per robot per step (DESIGN §4).

    Parameters
    ----------
    gain : float
        ``k`` [1/s] of the nominal SAFE law (eq. 3).
    backend : {"exact", "osqp", "cvxpy", "qpsolvers"}
        QP backend (``"cvxpy:SOLVER"`` / ``"qpsolvers:SOLVER"`` accepted). ``"exact"``
        solves all robots of a step at once (vectorised closed form).
    solver : str, optional
        Solver of the ``cvxpy`` (default ``CLARABEL``) or ``qpsolvers`` (default
        ``daqp``) backend.
    box : bool
        Add ``|u_x|, |u_y| ≤ max_speed`` rows.
    neighbour_motion : {"static", "estimate"}
        ``b_c = 0`` (the paper's ``ġ ≤ 0`` with the neighbour held still) or
        ``b_c = −∂g/∂q_source · v̂_source`` (its estimated velocity).
    recovery_rate : float
        ``κ`` [1/s]: ``b_c −= κ g_c`` for a violated constraint (``g_c ≥ 0``).
    slack_weight : float
        Weight ``w`` of the positivity row's slack when relaxed.
    on_infeasible : {"relax", "raise", "stop"}
        After the positivity row is relaxed, a still infeasible QP has its negative
        rates relaxed to 0 (``"relax"``), raises :class:`~qpformation.InfeasibleQP`
        naming the robot and rows (``"raise"``), or commands zero (``"stop"``).
    feedforward : bool
        Add the leader's estimated velocity to ``u_nom``.
    name : str, optional
        Label (default ``"qp-BACKEND"``).
    **solver_options
        Passed to the backend untouched (e.g. OSQP settings).

    Notes
    -----
    ``ControlOutput.info`` holds per-robot arrays (n,): ``status`` (``QP_SKIPPED`` 0,
    ``QP_OPTIMAL`` 1, ``QP_RELAXED_POSITIVITY`` 2, ``QP_RELAXED_RATES`` 3,
    ``QP_STOPPED`` 4), ``relaxed`` (bool), ``stopped`` (bool), ``rows`` (rows of the
    robot's QP) and ``solve_time`` [s] (for ``exact``: the batch time shared equally by
    the robots that had a QP). ``ControlOutput.alpha`` is ``α* = λ/k`` of the nearest
    active constraint's row for CRITICAL robots (comparable with eq. 6), NaN otherwise.
    """

    def __init__(self, gain: float = 1.0, backend: str = "exact", solver: str | None = None,
                 box: bool = True, neighbour_motion: str = "static",
                 recovery_rate: float = 1.0, slack_weight: float = 1e4,
                 on_infeasible: str = "relax", feedforward: bool = False,
                 name: str | None = None, **solver_options: Any):
        self.options = FilterOptions(gain=v.real(gain, "QPSafetyFilter.gain", positive=True),
                                     box=box, neighbour_motion=neighbour_motion,
                                     recovery_rate=recovery_rate, feedforward=feedforward,
                                     slack_weight=slack_weight)
        if on_infeasible not in POLICIES[:3]:
            raise InvalidInputError("QPSafetyFilter.on_infeasible must be 'relax', 'raise' or "
                                    f"'stop', got {on_infeasible!r}")
        if not isinstance(backend, str):
            raise InvalidInputError(f"QPSafetyFilter.backend must be a name, got {backend!r}")
        kind, _, suffix = backend.partition(":")
        self.backend = kind
        self.solver = solver if solver is not None else (suffix or None)
        self.on_infeasible = on_infeasible
        self.solver_options = dict(solver_options)
        self.name = name or (f"qp-{kind}" + (f":{self.solver}" if self.solver else ""))
        # fail early on a missing backend or a bad solver name
        self._backend: Backend | None = None
        if kind != "exact" or self.solver is not None or solver_options:
            self._backend = make_backend(kind, self.solver, **self.solver_options)
        self._net: Network | None = None
        self._by_target: NDArray[np.intp] | None = None

    @property
    def gain(self) -> float:
        """``k`` [1/s]."""
        return self.options.gain

    def params(self) -> dict[str, Any]:
        """The parameters, JSON-able (stored in a run's metadata)."""
        o = self.options
        return {"gain": o.gain, "backend": self.backend, "solver": self.solver, "box": o.box,
                "neighbour_motion": o.neighbour_motion, "recovery_rate": o.recovery_rate,
                "slack_weight": o.slack_weight, "on_infeasible": self.on_infeasible,
                "feedforward": o.feedforward,
                "solver_options": {k: val for k, val in self.solver_options.items()
                                   if isinstance(val, (int, float, str, bool))}}

    def __repr__(self) -> str:
        return f"QPSafetyFilter({', '.join(f'{k}={val!r}' for k, val in self.params().items())})"

    def reset(self, network: Network, dt: float) -> None:
        """Fresh per-robot solver objects for a new network (idempotent for the same one)."""
        if network is self._net:
            return
        self._net = network
        self._by_target = np.argsort(network.target, kind="stable")
        if self.backend != "exact":
            self._backend = make_backend(self.backend, self.solver, **self.solver_options)

    # -- one step ---------------------------------------------------------------------
    def compute(self, network: Network, views: Views) -> ControlOutput:
        """Each robot's QP from its local view; all robots at once with ``exact``."""
        net, opts = network, self.options
        if self._net is not network:
            self.reset(network, 0.0)
        terms = team_terms(net, views, opts)
        n = net.n
        u = terms.u_nom
        if opts.box:
            u = np.minimum(np.maximum(u, -net.max_speed), net.max_speed)
        else:
            u = u.copy()
        status = np.zeros(n, dtype=np.int8)
        nrows = np.full(n, 4 if opts.box else 0, dtype=np.int16)
        stime = np.zeros(n)
        alpha = np.full(n, np.nan)
        qp_rows = terms.modes.nonzero()[0]
        # the exact backend's common case in one pass; the general path otherwise
        plain = (len(qp_rows) == 0 or (self.backend == "exact" and self._backend is None and
                 self._fused_exact(net, terms, qp_rows, u, status, nrows, stime, alpha)))
        if not plain:
            batch = assemble(net, terms, opts, qp_rows, self._by_target, every_active=True)
            if self.backend == "exact" and self._backend is None:
                x, z, code, per = self._solve_exact(net, batch)
                stime[qp_rows] = per
            else:
                x, z, code, times = self._solve_loop(net, batch)
                stime[qp_rows] = times
            u[qp_rows] = x
            status[qp_rows] = code
            nrows[qp_rows] += (batch.kinds >= 0).sum(axis=1)
            # α* = λ/k of the nearest active constraint's row (largest g; the first
            # such edge on ties, as nearest_active), for CRITICAL robots (eq. 5)
            gr = np.where(batch.kinds == ROW_CONSTRAINT, terms.g[batch.edges], -np.inf)
            slot = np.argmax(gr, axis=1)
            lam = z[np.arange(batch.size), slot]
            crit = batch.modes == _CRITICAL
            alpha[qp_rows[crit]] = lam[crit] / opts.gain
        if plain:
            relaxed = np.zeros(n, dtype=bool)
            stopped = np.zeros(n, dtype=bool)
        else:
            relaxed = (status == QP_RELAXED_POSITIVITY) | (status == QP_RELAXED_RATES)
            stopped = status == QP_STOPPED
        info = {"status": status, "relaxed": relaxed, "stopped": stopped,
                "rows": nrows, "solve_time": stime}
        return ControlOutput(u, terms.modes, alpha, terms.g, terms.active, info)

    def _fused_exact(self, net: Network, terms: TeamTerms, qp_rows: NDArray[np.intp],
                     u: FloatArray, status: NDArray[np.int8], nrows: NDArray[np.int16],
                     stime: FloatArray, alpha: FloatArray) -> bool:
        """The ``exact`` step's common case: rows built and solved in one pass.

        The same rows as :func:`~qpformation.qp.problem.assemble` (constraint rows
        ``ġ_c ≤ b_c``, then eq. 6's unit positivity row, padded) are written straight
        into the component arrays the solver works on
        (:func:`~qpformation.qp.exact.solve_box_xy`), with no :class:`QPBatch`. If every
        robot's QP is solved as built, the outputs are written (``u``, ``status``,
        ``nrows``, ``stime``, ``alpha``, as the general path would) and True is returned;
        otherwise nothing is written and False sends the step down the general path
        (relaxation and the infeasibility policy).
        """
        opts = self.options
        by_target = self._by_target
        assert by_target is not None
        k = len(qp_rows)
        slot_of = np.full(net.n, -1, dtype=np.intp)
        slot_of[qp_rows] = np.arange(k)
        act = by_target[terms.active[by_target]]              # active edges, by target
        tj = slot_of[net.target[act]]
        counts = np.bincount(tj, minlength=k)
        cmax = int(counts.max())
        rank = np.arange(len(act)) - (np.cumsum(counts) - counts)[tj]
        g = cmax + 1
        gx = np.zeros((k, g))
        gy = np.zeros((k, g))
        h = np.ones((k, g))                                    # padding: 0·u ≤ 1
        grad = terms.grad_target[act]
        gx[tj, rank] = grad[:, 0]                              # ġ_c ≤ b_c (DESIGN §4)
        gy[tj, rank] = grad[:, 1]
        h[tj, rank] = terms.rate[act]
        crit = terms.modes[qp_rows] == _CRITICAL
        gp = terms.grad_phi[qp_rows]
        norm = np.sqrt(np.einsum("ij,ij->i", gp, gp))
        pos = crit & (norm > _EPS_GRAD)
        scale = pos / np.where(pos, norm, 1.0)
        gx[:, cmax] = gp[:, 0] * scale                         # eq. 6: â_φ·u ≤ 0
        gy[:, cmax] = gp[:, 1] * scale
        h[:, cmax] = ~pos
        vmax = net.max_speed if opts.box else np.inf
        t0 = time.perf_counter()
        x, z, found = _split_xy(terms.u_nom[qp_rows], gx, gy, h, vmax, counts)
        if not found.all():
            return False
        stime[qp_rows] = (time.perf_counter() - t0) / k
        u[qp_rows] = x
        status[qp_rows] = QP_OPTIMAL
        nrows[qp_rows] += counts + pos
        # α* = λ/k of the nearest active constraint's row (largest g; the first such
        # edge on ties, as nearest_active), for CRITICAL robots (eq. 5)
        if g == 2:
            lam = z[:, 0]                                      # the only constraint row
        else:
            gr = np.full((k, g), -np.inf)
            gr[tj, rank] = terms.g[act]
            lam = z[np.arange(k), np.argmax(gr, axis=1)]
        alpha[qp_rows[crit]] = lam[crit] / opts.gain
        return True

    def _infeasible(self, net: Network, batch: QPBatch, j: int) -> InfeasibleQP:
        prob = batch.problem(j, net, self.options.slack_weight)
        hard = prob.kinds != ROW_POSITIVITY
        rows = prob.row_labels(hard)
        return InfeasibleQP(
            f"robot {prob.robot!r}: its QP is infeasible even with the positivity row "
            f"relaxed; hard rows {list(rows)} with b = {prob.b[hard].round(6).tolist()} "
            "(use on_infeasible='relax' or 'stop', or a larger max_speed)",
            robot=prob.robot, rows=rows)

    def _solve_exact(self, net: Network, batch: QPBatch
                     ) -> tuple[FloatArray, FloatArray, NDArray[np.int8], float]:
        """The batch path: general rows ``z`` (k, g) are returned (box duals dropped)."""
        t0 = time.perf_counter()
        vmax, ng = batch.vmax, batch.b.shape[1]
        # fast path (P = I, box in closed form), then the general enumeration with the
        # box as rows for the robots it leaves unresolved (degenerate corners, infeasible)
        x, z, found = _solve_split(batch, vmax)
        if found.all():                                   # the common case
            code = np.full(len(found), QP_OPTIMAL, dtype=np.int8)
            return x, z, code, (time.perf_counter() - t0) / batch.size
        code = np.where(found, QP_OPTIMAL, QP_STOPPED).astype(np.int8)
        miss = np.flatnonzero(~found)
        if len(miss):
            A, b, kinds, _ = batch.full
            I2 = np.broadcast_to(np.eye(2), (len(miss), 2, 2))
            xl, zl, fl = solve_batch(I2, batch.q[miss], A[miss], b[miss])
            x[miss[fl]], z[miss[fl]] = xl[fl], zl[fl, :ng]
            found[miss[fl]] = True
            code[miss[fl]] = QP_OPTIMAL
            miss = miss[~fl]
            # 1. the positivity row becomes a slack of weight w (P += w â âᵀ), for the
            #    robots that have one (UNSAFE robots have none)
            pm = miss[(kinds[miss] == ROW_POSITIVITY).any(axis=1)]
            if len(pm):
                Am, bm = A[pm].copy(), b[pm].copy()
                pos = kinds[pm] == ROW_POSITIVITY
                a = np.where(pos[..., None], Am, 0.0).sum(axis=1)
                Pm = np.eye(2) + self.options.slack_weight * np.einsum("ka,kb->kab", a, a)
                Am[pos] = 0.0
                bm[pos] = 1.0
                xm, zm, fm = solve_batch(Pm, batch.q[pm], Am, bm)
                x[pm[fm]], z[pm[fm]] = xm[fm], zm[fm, :ng]
                code[pm[fm]] = QP_RELAXED_POSITIVITY
                found[pm[fm]] = True
            miss = np.flatnonzero(~found)
            if len(miss):
                if self.on_infeasible == "raise":
                    raise self._infeasible(net, batch, int(miss[0]))
                if self.on_infeasible == "stop":
                    x[miss] = 0.0
                    z[miss] = 0.0
                else:
                    # 2. the negative rates relaxed to 0: u = 0 is feasible
                    bm = np.where(kinds[miss] == ROW_CONSTRAINT, np.maximum(b[miss], 0.0),
                                  b[miss])
                    I2 = np.broadcast_to(np.eye(2), (len(miss), 2, 2))
                    xm, zm, fm = solve_batch(I2, batch.q[miss], A[miss], bm)
                    if not fm.all():
                        raise SolverError(
                            "exact backend found no optimum of a relaxed QP that u = 0 "
                            f"satisfies (robot {net.robots[int(batch.rows_of[miss[~fm][0]])]!r})")
                    x[miss], z[miss] = xm, zm[:, :ng]
                    code[miss] = QP_RELAXED_RATES
        per = (time.perf_counter() - t0) / batch.size
        return x, z, code, per

    def _solve_loop(self, net: Network, batch: QPBatch
                    ) -> tuple[FloatArray, FloatArray, NDArray[np.int8], FloatArray]:
        be = self._backend
        assert be is not None
        A_all, b_all, k_all, _ = batch.full
        k, ng = batch.b.shape
        # each robot's rows first, padding last: its problem is a plain slice
        order = np.argsort(k_all < 0, axis=1, kind="stable")
        A_all = np.take_along_axis(A_all, order[..., None], axis=1)
        b_all = np.take_along_axis(b_all, order, axis=1)
        k_all = np.take_along_axis(k_all, order, axis=1)
        count = (k_all >= 0).sum(axis=1).tolist()
        keys = batch.rows_of.tolist()
        x = np.zeros((k, 2))
        zc = np.zeros((k, A_all.shape[1]))
        code = np.empty(k, dtype=np.int8)
        times = np.empty(k)
        with getattr(be, "silenced", nullcontext)():
            for j in range(k):
                code[j] = self._solve_one(be, net, batch, j, keys[j], A_all[j, :count[j]],
                                          b_all[j, :count[j]], k_all[j, :count[j]],
                                          x, zc, times)
        z = np.zeros_like(zc)
        np.put_along_axis(z, order, zc, axis=1)
        return x, z[:, :ng], code, times

    def _solve_one(self, be: Backend, net: Network, batch: QPBatch, j: int, key: int,
                   A: FloatArray, b: FloatArray, kd: NDArray[np.int8], x: FloatArray,
                   zc: FloatArray, times: FloatArray) -> int:
        """One robot's solve with the infeasibility policy; writes x[j], zc[j], times[j]."""
        t0 = time.perf_counter()
        w = self.options.slack_weight
        P = np.eye(2)   # fresh: some solvers want a writable buffer
        q = batch.q[j]
        r = len(b)
        if True:
            xj, zj, st = self._call(be, net, key, P, q, A, b)
            c = QP_OPTIMAL
            if st != "optimal":
                pos = kd == ROW_POSITIVITY
                if pos.any():
                    a = A[pos][0]
                    hard = ~pos
                    xj, zh, st = self._call(be, net, key, P + w * np.outer(a, a), q, A[hard],
                                            b[hard])
                    if zh is not None:
                        zj = np.zeros(r)
                        zj[hard] = zh
                    c = QP_RELAXED_POSITIVITY
            if st != "optimal":
                if self.on_infeasible == "raise":
                    raise self._infeasible(net, batch, j)
                if self.on_infeasible == "stop":
                    xj, zj, c = np.zeros(2), np.zeros(r), QP_STOPPED
                else:
                    br = np.where(kd == ROW_CONSTRAINT, np.maximum(b, 0.0), b)
                    xj, zj, st = self._call(be, net, key, P, q, A, br)
                    if st != "optimal":
                        raise SolverError(f"backend {be.name!r} found no optimum for robot "
                                          f"{net.robots[key]!r} of a relaxed QP that u = 0 "
                                          "satisfies")
                    c = QP_RELAXED_RATES
            assert xj is not None and zj is not None
            x[j] = xj
            zc[j, :r] = zj
            times[j] = time.perf_counter() - t0
        return c

    @staticmethod
    def _call(be: Backend, net: Network, key: int, P: FloatArray, q: FloatArray,
              A: FloatArray, b: FloatArray
              ) -> tuple[FloatArray | None, FloatArray | None, str]:
        try:
            return be.solve(P, q, A, b, key=key)
        except SolverError:
            raise
        except Exception as exc:
            raise SolverError(f"backend {be.name!r} failed for robot {net.robots[key]!r}: "
                              f"{exc}") from exc


_SPLIT_MIN = 512


def _solve_split(batch: QPBatch, vmax: float
                 ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """:func:`solve_batch_box` on the batch; a large batch is split in two.

    The padded width is that of the robot with the most active rows; with many robots
    the work grows with it (``k·g²``), so the robots with at most one constraint row
    (nearly all) are solved in a batch two rows wide and the others apart.
    """
    counts = (batch.kinds == ROW_CONSTRAINT).sum(axis=1)
    return _split_xy(batch.u_nom, np.ascontiguousarray(batch.A[..., 0]),
                     np.ascontiguousarray(batch.A[..., 1]), batch.b, vmax, counts)


def _split_xy(u0: FloatArray, gx: FloatArray, gy: FloatArray, h: FloatArray, vmax: float,
              counts: NDArray[np.intp]) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """:func:`~qpformation.qp.exact.solve_box_xy`, a large batch split by width.

    ``counts`` (k,) is the number of constraint rows of each robot (packed first, the
    positivity slot last, as :func:`~qpformation.qp.problem.assemble` lays them out).
    With at least ``_SPLIT_MIN`` robots the ones with at most one constraint row are
    solved two columns wide (their row and the positivity slot), the others apart.
    """
    k, g = h.shape
    if k < _SPLIT_MIN or g <= 2:
        return solve_box_xy(u0, gx, gy, h, vmax)
    narrow = counts <= 1
    if narrow.all() or not narrow.any():
        return solve_box_xy(u0, gx, gy, h, vmax)
    cols = np.array([0, g - 1])
    nr, wr = np.flatnonzero(narrow), np.flatnonzero(~narrow)
    x = np.empty((k, 2))
    z = np.zeros((k, g))
    found = np.empty(k, dtype=bool)
    xn, zn, fn = solve_box_xy(u0[nr], gx[nr][:, cols], gy[nr][:, cols], h[nr][:, cols], vmax)
    x[nr], found[nr] = xn, fn
    z[nr[:, None], cols] = zn
    xw, zw, fw = solve_box_xy(u0[wr], gx[wr], gy[wr], h[wr], vmax)
    x[wr], z[wr], found[wr] = xw, zw, fw
    return x, z, found


# -- experiment names -------------------------------------------------------------------
def _factory(kind: str, needs_solver: bool) -> Any:
    def make(arg: str | None, params: dict[str, Any]) -> QPSafetyFilter:
        if arg and not needs_solver and kind != "cvxpy":
            raise InvalidInputError(f"controller 'qp-{kind}' takes no ':{arg}' argument")
        if needs_solver and not arg and "solver" not in params:
            raise InvalidInputError(f"controller 'qp-{kind}' needs a solver: "
                                    f"'qp-{kind}:SOLVER', e.g. 'qp-qpsolvers:daqp'")
        if arg:
            params = {**params, "solver": arg}
        params.setdefault("name", f"qp-{kind}" + (f":{params['solver']}"
                                                  if params.get("solver") else ""))
        return QPSafetyFilter(backend=kind, **params)
    return make


register_controller("qp-exact", _factory("exact", False))
register_controller("qp-osqp", _factory("osqp", False))
register_controller("qp-cvxpy", _factory("cvxpy", False))
register_controller("qp-qpsolvers", _factory("qpsolvers", True))
