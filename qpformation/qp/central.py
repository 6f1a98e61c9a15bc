"""The centralised team QP: one problem over every robot's command (docs/design.md §14).

Unlike the per-robot filter (:mod:`qpformation.qp.problem`), whose rows hold one
robot's command each, every row here is a constraint's condition written jointly in
both its robots' commands. With ``x = (u_1, …, u_n)`` the problem is

.. math::
    \\min_x \\sum_i \\tfrac12 \\|u_i - \\bar u_i\\|^2 \\quad\\text{s.t.}\\quad
    \\partial_s g_c\\cdot u_s + \\partial_t g_c\\cdot u_t \\le b_c \\;(\\text{live } c),\\quad
    \\hat a_{\\phi,i}\\cdot u_i \\le 0 \\;(\\text{CRITICAL } i),\\quad
    u_i \\in V_i \\;(\\text{robots in a row}),

where ``ū_i`` is eq. 3 saturated by norm to the speed limit ``v`` (the motion the
law would make) and ``V_i`` is the speed limit inside the QP: a regular ``N``-gon
inscribed in the disc of radius ``v`` with a vertex on ``ū_i`` (so ``ū_i ∈ V_i``),
or the disc itself (a second-order cone; backends ``clarabel`` and ``cvxpy`` only).
The speed limit must be inside the QP: the robot model saturates each robot's
command separately, and scaling one robot of a joint row and not the other breaks
the row.

``safety="paper"``
    A row for every active constraint (``g_c ≥ δ_c``): ``ġ_c ≤ b_c`` with both
    robots' terms, ``b_c = max(−κ max(g_c, 0), −ρ_c/2)`` (recovery of a violated
    constraint, capped at half the closing rate ``ρ_c = (‖∂_s g‖ + ‖∂_t g‖) v`` the
    speed limits allow, so that the row alone is feasible).
``safety="sampled"``
    The joint sampled-time condition ``g(k+1) ≤ T_c = min(0, (1−γ)g_c) − ε_num``.
    With ``∇²g ⪯ L I`` in each robot's position, the joint Hessian is ``⪯ 2L I`` (for
    jointly convex ``g``, ``|xᵀCy| ≤ √(xᵀAx · yᵀBy)`` for the off-diagonal block), so
    ``g(k+1) ≤ g + dt ∂g·x_c + L dt² (‖u_s‖² + ‖u_t‖²)`` (exact up to the rounding
    for a range constraint's worst case, ``L = 2``). With both speeds ``≤ v`` the row
    ``∂_s g·u_s + ∂_t g·u_t ≤ b_c = (T_c − g_c)/dt − 2L dt v²`` implies it; it is
    live where it can bind within the speed limits, ``b_c < (‖∂_s g‖ + ‖∂_t g‖) v``.
    The sum of the per-robot filter's two rows of a constraint is this row. A
    violated constraint (possible only after a fault) is asked to recover,
    ``T_c = (1−γ)g_c``, with ``b_c`` capped at ``−ρ_c/2`` as for ``"paper"``.

``fault_tolerant=True`` (``"sampled"`` only)
    Each edge also gets its two one-robot rows, the condition with the other robot
    stopped: ``∂_s g·u_s ≤ (T_c − g_c)/dt − ½L dt v²`` (``g(q_s + dt u_s, q_t) ≤ T_c``)
    and the same for the target. ``g`` along ``(q_s + σ_s dt u_s, q_t + σ_t dt u_t)``
    is convex in ``(σ_s, σ_t)``, so its largest value on the square ``[0, 1]²`` is at
    a corner: the corners are ``g_c ≤ T_c`` (both still), the two one-robot rows and the
    joint row. So the step keeps ``g ≤ 0`` whatever factor in ``[0, 1]`` a fault
    applies to either robot. The per-robot filter asks each robot for the same with
    its step doubled (``(T_c − g_c)/(2dt) − L dt v²``), a smaller set.

Eq. 6's positivity row ``â_φ·u_i ≤ 0`` (``â_φ = ∇φ/‖∇φ‖``) enters for every
CRITICAL robot that is in a row. Robots in no row are not in the problem (their
command is eq. 3).

:func:`build_central` returns the inspectable :class:`CentralProblem`; a
:class:`TeamSolver` solves it (:func:`make_team_solver`); :func:`solve_central` is
the one relaxation ladder, the same as the per-robot filter's, applied to the whole
problem.
"""

from __future__ import annotations

import ctypes
import os
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import Any, Protocol

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..errors import BackendNotAvailable, InfeasibleQP, InvalidInputError, SolverError
from ..laws import TeamTerms
from ..model.modes import Mode
from ..model.network import Network
from .problem import NUMERIC_MARGIN, SAFETY
from .status import QPStatus

__all__ = [
    "SPEED_LIMITS",
    "TEAM_BACKENDS",
    "CentralProblem",
    "CentralSolution",
    "TeamGraph",
    "TeamSolver",
    "build_central",
    "central_scale",
    "make_team_solver",
    "solve_central",
]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: The backends of the team QP.
TEAM_BACKENDS = ("osqp", "clarabel", "cvxpy")
#: How the speed limit enters the team QP: an inscribed polygon (a QP) or the disc (SOCP).
SPEED_LIMITS = ("polygon", "disc")
_CONE_BACKENDS = ("clarabel", "cvxpy")
_EPS_GRAD = 1e-12
_CRITICAL = int(Mode.CRITICAL)


@dataclass(frozen=True)
class TeamGraph:
    """The robots and edges one team QP is over: what its sparsity pattern and names need.

    A :class:`~qpformation.Network` is one (every robot and edge);
    :meth:`of` gives one team of a union of teams (:meth:`Network.teams
    <qpformation.Network.teams>`), numbered as that team is alone.

    Attributes
    ----------
    n : int
        Robots.
    source, target : ndarray of int (m,)
        Rows of each edge's robots.
    constraints : tuple of Constraint
        The edges, in column order (their labels name the rows in errors).
    """

    n: int
    source: NDArray[np.intp]
    target: NDArray[np.intp]
    constraints: tuple[Any, ...]

    @property
    def m(self) -> int:
        """Edges."""
        return len(self.source)

    @classmethod
    def of(cls, network: Network, rows: NDArray[np.intp], edges: NDArray[np.intp]
           ) -> TeamGraph:
        """The team of ``network`` with robot rows ``rows`` and edge columns ``edges``.

        Both ascending, and every edge's robots among ``rows``.
        """
        local = np.full(network.n, -1, dtype=np.intp)
        local[rows] = np.arange(len(rows), dtype=np.intp)
        return cls(len(rows), local[network.source[edges]], local[network.target[edges]],
                   tuple(network.constraints[int(e)] for e in edges))


@dataclass(frozen=True)
class CentralProblem:
    """One step's team QP, on arrays of the whole network (rows masked by ``*_on``).

    Attributes
    ----------
    u0 : ndarray (n, 2)
        ``ū``: eq. 3 saturated by norm to ``vmax`` [m/s].
    grad_source, grad_target : ndarray (m, 2)
        ``∂g/∂q_s``, ``∂g/∂q_t`` of each edge [constraint units / m].
    b : ndarray (m,)
        Right-hand side of each edge's joint row [constraint units / s].
    row_on : ndarray of bool (m,)
        The edge's row is in the problem (paper: active; sampled: can bind).
    pos_a : ndarray (n, 2)
        Unit positivity normals ``â_φ`` (eq. 6).
    pos_on : ndarray of bool (n,)
        The robot's positivity row is in the problem (CRITICAL and in a row).
    in_qp : ndarray of bool (n,)
        The robot is in some joint row (its speed limit is in the problem).
    heading : ndarray (n,)
        Direction [rad] of the polygon's first vertex (the direction of ``ū``).
    sides : int
        ``N`` of the speed polygon.
    speed : {"polygon", "disc"}
    vmax : float
        Speed limit ``v`` [m/s].
    source, target : ndarray of int (m,)
        Robot rows of each edge.
    g : ndarray (m,)
        Constraint values [constraint units].
    bound : ndarray (m,)
        ``T_c`` (``safety="sampled"``; +inf otherwise).
    curvature : ndarray (m,)
        ``L`` of each edge (``safety="sampled"``).
    dt : float
        Control period [s].
    safety : {"paper", "sampled"}
    single_b : ndarray (m, 2)
        Right-hand sides of each edge's one-robot rows ``∂_s g·u_s ≤ β_s`` and
        ``∂_t g·u_t ≤ β_t`` (``fault_tolerant``) [constraint units / s].
    single_on : ndarray of bool (m, 2)
        Which one-robot rows are in the problem (none unless ``fault_tolerant``).
    relaxed : str
        ``"none"``, ``"positivity"`` (the positivity rows turned into a penalty of
        weight ``slack_weight``) or ``"rates"`` (also every negative ``b_c`` raised to 0).
    slack_weight : float
        ``w`` [dimensionless] of the positivity penalty.
    """

    u0: FloatArray
    grad_source: FloatArray
    grad_target: FloatArray
    b: FloatArray
    row_on: BoolArray
    pos_a: FloatArray
    pos_on: BoolArray
    in_qp: BoolArray
    heading: FloatArray
    sides: int
    speed: str
    vmax: float
    source: NDArray[np.intp]
    target: NDArray[np.intp]
    g: FloatArray
    bound: FloatArray
    curvature: FloatArray
    dt: float
    safety: str
    single_b: FloatArray
    single_on: NDArray[np.bool_]
    relaxed: str = "none"
    slack_weight: float = 1e4

    @property
    def n(self) -> int:
        """Robots of the network."""
        return int(len(self.u0))

    def part(self, rows: NDArray[np.intp], edges: NDArray[np.intp]) -> CentralProblem:
        """The problem of one team alone: robot rows ``rows``, edge columns ``edges``.

        ``rows`` and ``edges`` are ascending and hold every robot of those edges (a
        team of :meth:`Network.teams <qpformation.Network.teams>`); the part is the
        team's own problem, numbered as the team alone, with the same numbers.
        """
        local = np.full(self.n, -1, dtype=np.intp)
        local[rows] = np.arange(len(rows), dtype=np.intp)
        return replace(self, u0=self.u0[rows], grad_source=self.grad_source[edges],
                       grad_target=self.grad_target[edges], b=self.b[edges],
                       row_on=self.row_on[edges], pos_a=self.pos_a[rows],
                       pos_on=self.pos_on[rows], in_qp=self.in_qp[rows],
                       heading=self.heading[rows], source=local[self.source[edges]],
                       target=local[self.target[edges]], g=self.g[edges],
                       bound=self.bound[edges], curvature=self.curvature[edges],
                       single_b=self.single_b[edges], single_on=self.single_on[edges])

    @property
    def rows(self) -> int:
        """Rows in the problem: joint, positivity and (polygon) speed rows."""
        speed = self.sides * int(self.in_qp.sum()) if self.speed == "polygon" else 0
        return int(self.row_on.sum() + self.single_on.sum() + self.pos_on.sum()) + speed

    def polygon(self) -> tuple[FloatArray, float]:
        """Normals (n, N, 2) and offset ``v cos(π/N)`` [m/s] of the speed polygons."""
        k = np.arange(self.sides)
        ang = self.heading[:, None] + (2 * k + 1) * np.pi / self.sides
        return np.stack([np.cos(ang), np.sin(ang)], axis=-1), self.vmax * np.cos(
            np.pi / self.sides)

    def objective(self, u: Any) -> float:
        """``Σᵢ ½‖uᵢ − ūᵢ‖²`` (+ the positivity penalty when relaxed) [m²/s²]."""
        x = np.asarray(u, dtype=float)
        d = x - self.u0
        out = 0.5 * float(np.einsum("ij,ij->", d, d))
        if self.relaxed != "none":
            s = np.einsum("ij,ij->i", self.pos_a, x)[self.pos_on]
            out += 0.5 * self.slack_weight * float(s @ s)
        return out

    def joint(self, u: Any) -> FloatArray:
        """``∂_s g·u_s + ∂_t g·u_t`` of every edge (m,) at the team's commands ``u`` (n, 2)."""
        x = np.asarray(u, dtype=float)
        return np.asarray(np.einsum("ij,ij->i", self.grad_source, x[self.source])
                          + np.einsum("ij,ij->i", self.grad_target, x[self.target]))

    def single(self, u: Any) -> FloatArray:
        """``(∂_s g·u_s, ∂_t g·u_t)`` of every edge (m, 2) at the team's commands ``u``."""
        x = np.asarray(u, dtype=float)
        return np.stack([np.einsum("ij,ij->i", self.grad_source, x[self.source]),
                         np.einsum("ij,ij->i", self.grad_target, x[self.target])], axis=1)

    def violation(self, u: Any) -> float:
        """The largest violation ``max(row − bound)₊`` of the rows in the problem at ``u``."""
        x = np.asarray(u, dtype=float)
        worst = 0.0
        if self.row_on.any():
            worst = max(worst, float(np.max((self.joint(x) - self.b)[self.row_on])))
        if self.single_on.any():
            worst = max(worst, float(np.max((self.single(x) - self.single_b)[self.single_on])))
        if self.relaxed == "none" and self.pos_on.any():
            worst = max(worst, float(np.max(np.einsum("ij,ij->i", self.pos_a, x)[self.pos_on])))
        if self.in_qp.any():
            if self.speed == "polygon":
                normals, off = self.polygon()
                lhs = np.einsum("ikj,ij->ik", normals, x)[self.in_qp]
                worst = max(worst, float(np.max(lhs - off)))
            else:
                worst = max(worst, float(np.max(np.linalg.norm(x[self.in_qp], axis=1)
                                                - self.vmax)))
        return max(worst, 0.0)

    def compact(self) -> tuple[NDArray[np.intp], FloatArray, sp.csc_matrix, FloatArray,
                               sp.csc_matrix, NDArray[np.intp]]:
        """The problem over the robots in it: ``(robots, q, A, b, P, pos_rows)``.

        Variables are ``(u_r1x, u_r1y, u_r2x, …)`` for ``robots`` (increasing network
        rows). ``A x ≤ b`` holds the joint rows, then the positivity rows (unless
        relaxed), then the polygon rows (``speed="polygon"``); ``P`` is the identity
        plus the positivity penalty when relaxed.
        """
        robots = np.flatnonzero(self.in_qp)
        k = len(robots)
        col = np.full(self.n, -1, dtype=np.intp)
        col[robots] = np.arange(k)
        e = np.flatnonzero(self.row_on)
        r_e = np.arange(len(e))
        cs, ct = 2 * col[self.source[e]], 2 * col[self.target[e]]
        ce = np.stack([cs, cs + 1, ct, ct + 1], axis=1).ravel()
        keep = ce >= 0                           # a robot out of the problem: zero gradient
        rows = [np.repeat(r_e, 4)[keep]]
        cols = [ce[keep]]
        vals = [np.concatenate([self.grad_source[e], self.grad_target[e]],
                               axis=1).ravel()[keep]]
        bs = [self.b[e]]
        nr = len(e)
        for side, (who, grad) in enumerate(((self.source, self.grad_source),
                                             (self.target, self.grad_target))):
            es = np.flatnonzero(self.single_on[:, side])
            cw = 2 * col[who[es]]
            ok = cw >= 0
            es, cw = es[ok], cw[ok]
            rows.append(np.repeat(nr + np.arange(len(es)), 2))
            cols.append(np.stack([cw, cw + 1], axis=1).ravel())
            vals.append(grad[es].ravel())
            bs.append(self.single_b[es, side])
            nr += len(es)
        pos = np.flatnonzero(self.pos_on)
        if self.relaxed == "none" and len(pos):
            rp = nr + np.arange(len(pos))
            rows.append(np.repeat(rp, 2))
            cols.append(np.stack([2 * col[pos], 2 * col[pos] + 1], axis=1).ravel())
            vals.append(self.pos_a[pos].ravel())
            bs.append(np.zeros(len(pos)))
            nr += len(pos)
        if self.speed == "polygon" and k:
            normals, off = self.polygon()
            nk = normals[robots]                                    # (k, N, 2)
            rr = nr + np.arange(k * self.sides).reshape(k, self.sides)
            rows.append(np.repeat(rr.ravel(), 2))
            cc = np.stack([2 * np.arange(k), 2 * np.arange(k) + 1], axis=1)
            cols.append(np.broadcast_to(cc[:, None, :], (k, self.sides, 2)).ravel())
            vals.append(nk.ravel())
            bs.append(np.full(k * self.sides, off))
            nr += k * self.sides
        A = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(nr, 2 * k))
        w = np.where(self.pos_on[robots] & (self.relaxed != "none"), self.slack_weight, 0.0)
        a = self.pos_a[robots]
        blk = np.eye(2)[None] + w[:, None, None] * a[:, :, None] * a[:, None, :]  # (k, 2, 2)
        bi = 2 * np.arange(k)[:, None, None] + np.arange(2)[None, :, None]
        bj = 2 * np.arange(k)[:, None, None] + np.arange(2)[None, None, :]
        P = sp.csc_matrix((blk.ravel(), (np.broadcast_to(bi, blk.shape).ravel(),
                                         np.broadcast_to(bj, blk.shape).ravel())),
                          shape=(2 * k, 2 * k))
        return robots, -self.u0[robots].ravel(), A, np.concatenate(bs), P, pos

    def labels(self, network: Network | TeamGraph) -> tuple[str, ...]:
        """Labels of the joint rows in the problem (``"R2->R1"``)."""
        return tuple(network.constraints[int(e)].label for e in np.flatnonzero(self.row_on))


def _saturated(u: FloatArray, vmax: float) -> FloatArray:
    speed = np.sqrt(np.einsum("ij,ij->i", u, u))
    return np.asarray(u * np.minimum(1.0, vmax / np.maximum(speed, 1e-300))[:, None])


def _snap(b: FloatArray, dt: float) -> FloatArray:
    """Right-hand sides within ``ε_num/(2dt)`` below 0 taken as 0.

    At the fixed point of a row (``g`` where ``b = 0``) rounding leaves ``b`` a hair
    below 0, so that ``u = 0`` is infeasible by ~1e-11 and OSQP stalls (measured on
    random faulted trees). Raising ``b`` by at most ``ε_num/(2dt)`` raises the bound
    on ``g(k+1)`` by at most ``ε_num/2``: ``g(k+1) ≤ −ε_num/2`` still.
    """
    return np.asarray(np.where((b < 0) & (b >= -NUMERIC_MARGIN / (2.0 * dt)), 0.0, b))


def build_central(network: Network, terms: TeamTerms, safety: str, dt: float, *,
                  gamma: float = 0.5, recovery_rate: float = 1.0, sides: int = 16,
                  speed: str = "polygon", slack_weight: float = 1e4,
                  fault_tolerant: bool = False) -> CentralProblem:
    """The team QP of one step from the team's terms (see the module docstring).

    Parameters
    ----------
    network : Network
    terms : TeamTerms
        From :func:`~qpformation.laws.team_terms` on the team's true positions.
    safety : {"paper", "sampled"}
    dt : float
        Control period [s].
    gamma : float
        ``γ ∈ (0, 1]`` of ``g(k+1) ≤ (1−γ)g(k)`` (``"sampled"``).
    recovery_rate : float
        ``κ`` [1/s] (``"paper"``).
    sides : int
        ``N ≥ 4`` of the speed polygon.
    speed : {"polygon", "disc"}
    slack_weight : float
        ``w`` of the positivity penalty when relaxed.
    fault_tolerant : bool
        ``"sampled"`` only: also each robot's one-robot row of every constraint, the
        condition with the other robot stopped (see the module docstring).
    """
    if safety not in SAFETY:
        raise InvalidInputError(f"safety must be 'paper' or 'sampled', got {safety!r}")
    net = network
    vmax = float(net.max_speed)
    g = terms.g
    gs, gt = terms.grad_source, terms.grad_target
    # the fastest a row's two robots can close in within their speed limits
    reach = (np.sqrt(np.einsum("ij,ij->i", gs, gs))
             + np.sqrt(np.einsum("ij,ij->i", gt, gt))) * vmax
    if safety == "paper":
        # ġ ≤ −κ g₊, the recovery capped at half the closing rate the speed limits allow
        # so that a violated constraint's row alone stays feasible
        b = np.maximum(-recovery_rate * np.maximum(g, 0.0), -0.5 * reach)
        row_on = np.asarray(terms.active, dtype=bool)
        bound = np.full(net.m, np.inf)
    else:
        curv = net.curvature
        # T_c: keep g ≤ 0 (and contract by 1−γ); a violated constraint (possible only
        # after a fault) is asked to recover at the same rate
        bound = np.where(g > 0, (1.0 - gamma) * g,
                         np.minimum(0.0, (1.0 - gamma) * g) - NUMERIC_MARGIN)
        b = (bound - g) / dt - 2.0 * curv * dt * vmax * vmax
        # a violated constraint's recovery asks at most half the closing speed the
        # speed limits allow, so that its row alone stays feasible
        b = np.where(g > 0, np.maximum(b, -0.5 * reach), b)
        b = _snap(b, dt)
        row_on = b < reach                                          # can bind within v
    single_b = np.full((net.m, 2), np.inf)
    single_on = np.zeros((net.m, 2), dtype=bool)
    if fault_tolerant:
        if safety != "sampled":
            raise InvalidInputError("fault_tolerant applies to safety='sampled' only")
        # g(q_s + dt·u_s, q_t) ≤ T_c and g(q_s, q_t + dt·u_t) ≤ T_c (the other stopped)
        ok = g <= 0
        for side, grad in enumerate((gs, gt)):
            bb = _snap((bound - g) / dt - 0.5 * curv * dt * vmax * vmax, dt)
            norm = np.sqrt(np.einsum("ij,ij->i", grad, grad))
            single_b[:, side] = bb
            single_on[:, side] = ok & (bb < norm * vmax) & (norm > _EPS_GRAD)
    in_qp = np.zeros(net.n, dtype=bool)          # robots whose command enters a row
    in_qp[net.source[row_on & (np.abs(gs).max(axis=1) > _EPS_GRAD)]] = True
    in_qp[net.target[row_on & (np.abs(gt).max(axis=1) > _EPS_GRAD)]] = True
    in_qp[net.source[single_on[:, 0]]] = True
    in_qp[net.target[single_on[:, 1]]] = True
    gp = terms.grad_phi
    norm = np.sqrt(np.einsum("ij,ij->i", gp, gp))
    pos_on = in_qp & (terms.modes == _CRITICAL) & (norm > _EPS_GRAD)
    pos_a = gp / np.where(norm > _EPS_GRAD, norm, 1.0)[:, None]               # eq. 6: â_φ
    u0 = _saturated(terms.u_nom, vmax)
    heading = np.arctan2(u0[:, 1], u0[:, 0])
    return CentralProblem(u0, gs, gt, b, row_on, pos_a, pos_on, in_qp, heading, int(sides),
                          speed, vmax, net.source, net.target, g, bound,
                          np.asarray(net.curvature, dtype=float), float(dt), safety,
                          single_b, single_on, slack_weight=float(slack_weight))


def relax_central(problem: CentralProblem, level: str) -> CentralProblem:
    """The problem with its positivity rows (``"positivity"``) or also its rates relaxed."""
    if level == "positivity":
        return replace(problem, relaxed="positivity")
    if level == "rates":
        return replace(problem, relaxed="rates", b=np.maximum(problem.b, 0.0),
                       single_b=np.maximum(problem.single_b, 0.0))
    raise InvalidInputError(f"relax_central: level must be 'positivity' or 'rates', "
                            f"got {level!r}")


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
        from . import osqp_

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
        u[3 * m + n:] = np.repeat(np.where(pr.in_qp, off, np.inf), self.sides)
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
            with _quiet():
                res = s.solve(raise_error=False)
            st = res.info.status_val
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
                with _quiet():
                    res = s.solve(raise_error=False)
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


_LIBC = ctypes.CDLL(None)


@contextmanager
def _quiet() -> Iterator[None]:
    """Silence C-level standard output (OSQP prints "Polishing not needed" from C)."""
    sys.stdout.flush()
    saved = os.dup(1)
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.close(null)
    try:
        yield
    finally:
        _LIBC.fflush(None)                        # C's buffer, before stdout comes back
        os.dup2(saved, 1)
        os.close(saved)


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
            bc = np.where(r % 3 == 0, problem.vmax, 0.0)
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
            cons.append(cp.norm(cp.reshape(xv, (k, 2), order="C"), axis=1) <= problem.vmax)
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


def make_team_solver(backend: str, network: Network | TeamGraph, sides: int, speed: str,
                     **options: Any) -> TeamSolver:
    """A team solver for ``network`` (or one team of it, :class:`TeamGraph`).

    Raises
    ------
    InvalidInputError
        An unknown backend, or ``speed="disc"`` (a second-order cone program) with a
        QP-only backend (``osqp``).
    BackendNotAvailable
        The backend's package is not installed (the message gives the install command).
    """
    kind, _, solver = str(backend).partition(":")
    if kind not in TEAM_BACKENDS:
        raise InvalidInputError(f"unknown team QP backend {backend!r}; known: "
                                f"{list(TEAM_BACKENDS)}")
    if speed not in SPEED_LIMITS:
        raise InvalidInputError(f"speed must be 'polygon' or 'disc', got {speed!r}")
    if speed == "disc" and kind not in _CONE_BACKENDS:
        raise InvalidInputError(
            f"backend {kind!r} solves QPs only; speed='disc' is a second-order cone "
            f"program: use backend='clarabel' or 'cvxpy', or speed='polygon'")
    if solver and kind != "cvxpy":
        raise InvalidInputError(f"team QP backend {kind!r} takes no solver, got {solver!r}")
    package = {"osqp": "osqp", "clarabel": "clarabel", "cvxpy": "cvxpy"}[kind]
    try:
        __import__(package)
    except ImportError as exc:
        raise BackendNotAvailable(f"team QP backend {kind!r} is not available: {exc}; install "
                                  f"it with `pip install {package}` (or "
                                  "`pip install qpformation[solvers]`)") from exc
    if kind == "osqp":
        return OSQPTeam(network, sides, **options)
    if kind == "clarabel":
        return ClarabelTeam(**options)
    return CvxpyTeam(solver or None, **options)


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


def solve_central(problem: CentralProblem, solver: TeamSolver, on_infeasible: str = "relax",
                  network: Network | TeamGraph | None = None) -> CentralSolution:
    """Solve the team QP with the per-robot filter's ladder, on the whole problem.

    As built; if infeasible, the positivity rows become a penalty of weight
    ``slack_weight``; if still infeasible: ``"relax"`` raises every negative ``b_c``
    to 0 (``u = 0`` is then feasible; should the solver still find nothing, the robots
    in the problem are commanded zero, ``STOPPED``), ``"stop"`` commands zero to every
    robot in the problem, ``"raise"`` raises :class:`~qpformation.InfeasibleQP`
    naming the rows.
    """
    if on_infeasible not in ("relax", "raise", "stop"):
        raise InvalidInputError(f"on_infeasible must be 'relax', 'raise' or 'stop', "
                                f"got {on_infeasible!r}")
    if not problem.in_qp.any():
        return CentralSolution(problem.u0.copy(), QPStatus.SKIPPED, problem, 0.0)
    total = 0.0
    x, t = solver.solve(problem)
    total += t
    if x is not None:
        return CentralSolution(x, QPStatus.OPTIMAL, problem, total)
    relaxed = relax_central(problem, "positivity")
    if problem.pos_on.any():
        x, t = solver.solve(relaxed)
        total += t
        if x is not None:
            return CentralSolution(x, QPStatus.RELAXED_POSITIVITY, relaxed, total)
    if on_infeasible == "raise":
        labels = problem.labels(network) if network is not None else tuple(
            f"edge {int(e)}" for e in np.flatnonzero(problem.row_on))
        raise InfeasibleQP(
            f"the team QP is infeasible even with the positivity rows relaxed; joint rows "
            f"{list(labels)} with b = {np.round(problem.b[problem.row_on], 6).tolist()} "
            "(use on_infeasible='relax' or 'stop', or a larger max_speed)",
            robot="", rows=labels)
    if on_infeasible == "stop":
        u = problem.u0.copy()
        u[problem.in_qp] = 0.0
        return CentralSolution(u, QPStatus.STOPPED, relaxed, total)
    rates = relax_central(problem, "rates")
    x, t = solver.solve(rates)
    total += t
    if x is None:        # u = 0 is feasible here: only a solver that stalls gets here
        u = problem.u0.copy()
        u[problem.in_qp] = 0.0
        return CentralSolution(u, QPStatus.STOPPED, rates, total)
    return CentralSolution(x, QPStatus.RELAXED_RATES, rates, total)


def central_scale(problem: CentralProblem, u: FloatArray) -> FloatArray:
    """Per-robot factors ``s`` (n,) that make the sampled joint condition hold exactly.

    Each live edge's bound ``g + dt·s·(∂g·x_c) + L dt² s² (‖u_s‖² + ‖u_t‖²) ≤ T_c`` is
    a quadratic in ``s`` that holds at ``s = 0`` when ``g ≤ T_c``; its largest root in
    ``[0, 1]`` is taken, and every robot of a connected group of edges in the problem
    gets the group's smallest (a joint row needs both its robots scaled alike). 1 for
    robots in no row.
    """
    from scipy.sparse.csgraph import connected_components

    n = problem.n
    out = np.ones(n)
    e = np.flatnonzero(problem.row_on)
    es, et = np.flatnonzero(problem.single_on[:, 0]), np.flatnonzero(problem.single_on[:, 1])
    if not (len(e) or len(es) or len(et)):
        return out
    dt = problem.dt
    src, tgt = problem.source[e], problem.target[e]
    w = (np.einsum("ij,ij->i", u[src], u[src]) + np.einsum("ij,ij->i", u[tgt], u[tgt]))
    L = problem.curvature
    us, ut = u[problem.source[es]], u[problem.target[et]]
    one = problem.single(u)
    # joint bounds, then the one-robot bounds g + dt·s·(∂g·u) + ½L dt² s² ‖u‖² ≤ T_c
    qa = np.concatenate([L[e] * dt * dt * w, 0.5 * L[es] * dt * dt * np.einsum(
        "ij,ij->i", us, us), 0.5 * L[et] * dt * dt * np.einsum("ij,ij->i", ut, ut)])
    qb = dt * np.concatenate([problem.joint(u)[e], one[es, 0], one[et, 1]])
    qc = np.concatenate([problem.g[e] - problem.bound[e], problem.g[es] - problem.bound[es],
                         problem.g[et] - problem.bound[et]])
    at_one = qa + qb + qc <= 0.0
    disc = np.sqrt(np.maximum(qb * qb - 4.0 * qa * qc, 0.0))
    pos_b = qb > 0
    den = np.where(pos_b, qb + disc, 2.0 * qa)
    num = np.where(pos_b, -2.0 * qc, disc - qb)
    root = np.where(den > 0, num / np.where(den > 0, den, 1.0), 1.0)
    s = np.where(at_one, 1.0, np.clip(root, 0.0, 1.0))
    s = np.where(qc > 0, 1.0, s)          # violated: no scale-down holds it; not limiting
    if np.all(s >= 1.0):
        return out
    graph = sp.coo_matrix((np.ones(len(e)), (src, tgt)), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    group = np.ones(int(label.max()) + 1)
    np.minimum.at(group, label[np.concatenate([src, problem.source[es], problem.target[et]])],
                  s)
    touched = problem.in_qp
    out[touched] = group[label[touched]]
    return out
