"""The centralised team QP: one problem over every robot's command (docs/design.md).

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

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import connected_components

from ..errors import InvalidInputError
from ..laws import TeamTerms
from ..model.modes import Mode
from ..model.network import Network
from ..model.robots import saturate
from .options import SAFETY
from .sampled import NUMERIC_MARGIN, rounding_margin, sampled_bound, stable_roots
from .status import EPS_GRAD  # noqa: E402

__all__ = ["SPEED_LIMITS", "CentralProblem", "TeamGraph", "build_central", "central_scale"]

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: How the speed limit enters the team QP: an inscribed polygon (a QP) or the disc (SOCP).
SPEED_LIMITS = ("polygon", "disc")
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
    vmax : ndarray (n,)
        Each robot's speed limit ``v`` [m/s].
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
    vmax: FloatArray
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
                       heading=self.heading[rows], vmax=self.vmax[rows],
                       source=local[self.source[edges]],
                       target=local[self.target[edges]], g=self.g[edges],
                       bound=self.bound[edges], curvature=self.curvature[edges],
                       single_b=self.single_b[edges], single_on=self.single_on[edges])

    @property
    def rows(self) -> int:
        """Rows in the problem: joint, positivity and (polygon) speed rows."""
        speed = self.sides * int(self.in_qp.sum()) if self.speed == "polygon" else 0
        return int(self.row_on.sum() + self.single_on.sum() + self.pos_on.sum()) + speed

    def polygon(self) -> tuple[FloatArray, FloatArray]:
        """Normals (n, N, 2) and offsets ``v cos(π/N)`` (n,) [m/s] of the speed polygons."""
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
                worst = max(worst, float(np.max(lhs - off[self.in_qp][:, None])))
            else:
                worst = max(worst, float(np.max(np.linalg.norm(x[self.in_qp], axis=1)
                                                - self.vmax[self.in_qp])))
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
            bs.append(np.repeat(off[robots], self.sides))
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


def _snap(b: FloatArray, dt: float, eps: float | FloatArray) -> FloatArray:
    """Right-hand sides within ``ε_num/(2dt)`` below 0 taken as 0.

    At the fixed point of a row (``g`` where ``b = 0``) rounding leaves ``b`` a hair
    below 0, so that ``u = 0`` is infeasible by ~1e-11 and OSQP stalls (measured on
    random faulted trees). Raising ``b`` by at most ``ε_num/(2dt)`` raises the bound
    on ``g(k+1)`` by at most ``ε_num/2``: ``g(k+1) ≤ −ε_num/2`` still.
    """
    return np.asarray(np.where((b < 0) & (b >= -eps / (2.0 * dt)), 0.0, b))


def build_central(network: Network, terms: TeamTerms, safety: str, dt: float, *,
                  gamma: float = 0.5, recovery_rate: float = 1.0, sides: int = 16,
                  speed: str = "polygon", slack_weight: float = 1e4,
                  fault_tolerant: bool = False,
                  positions: FloatArray | None = None) -> CentralProblem:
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
    positions : ndarray (n, 2), optional
        The true positions [m] (``"sampled"``): the rows' rounding margin grows with
        their coordinates (:func:`~qpformation.qp.sampled.rounding_margin`); without
        them, :data:`~qpformation.qp.sampled.NUMERIC_MARGIN`.
    """
    if safety not in SAFETY:
        raise InvalidInputError(f"safety must be 'paper' or 'sampled', got {safety!r}")
    net = network
    vmax = float(net.max_speed)
    speeds = np.asarray(net.max_speeds, dtype=float)
    uniform = bool(np.all(speeds == vmax))
    # each edge's source and target speed limits (one number for a team of one speed)
    vs: float | FloatArray = vmax if uniform else speeds[net.source]
    vt: float | FloatArray = vmax if uniform else speeds[net.target]
    g = terms.g
    gs, gt = terms.grad_source, terms.grad_target
    # the fastest a row's two robots can close in within their speed limits
    ns, nt = np.sqrt(np.einsum("ij,ij->i", gs, gs)), np.sqrt(np.einsum("ij,ij->i", gt, gt))
    both = ns + nt
    reach = both * vmax if uniform else ns * vs + nt * vt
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
        eps: float | FloatArray = NUMERIC_MARGIN
        if positions is not None:
            q = np.asarray(positions)
            eps = rounding_margin(both, curv, float(dt), vmax, float(np.abs(q).max(initial=0.0)),
                                  lambda: np.maximum(np.abs(q[net.source]).max(axis=1),
                                                     np.abs(q[net.target]).max(axis=1)))
        bound = np.where(g > 0, (1.0 - gamma) * g, sampled_bound(g, gamma, eps))
        # L dt² (‖u_s‖² + ‖u_t‖²) at the speed limits
        quad = 2.0 * curv * dt * vmax * vmax if uniform else curv * dt * (vs * vs + vt * vt)
        b = (bound - g) / dt - quad
        # a violated constraint's recovery asks at most half the closing speed the
        # speed limits allow, so that its row alone stays feasible
        b = np.where(g > 0, np.maximum(b, -0.5 * reach), b)
        b = _snap(b, dt, eps)
        row_on = b < reach                                          # can bind within v
    single_b = np.full((net.m, 2), np.inf)
    single_on = np.zeros((net.m, 2), dtype=bool)
    if fault_tolerant:
        if safety != "sampled":
            raise InvalidInputError("fault_tolerant applies to safety='sampled' only")
        # g(q_s + dt·u_s, q_t) ≤ T_c and g(q_s, q_t + dt·u_t) ≤ T_c (the other stopped)
        ok = g <= 0
        for side, (grad, v_side) in enumerate(((gs, vs), (gt, vt))):
            bb = _snap((bound - g) / dt - 0.5 * curv * dt * v_side * v_side, dt, eps)
            norm = np.sqrt(np.einsum("ij,ij->i", grad, grad))
            single_b[:, side] = bb
            single_on[:, side] = ok & (bb < norm * v_side) & (norm > EPS_GRAD)
    in_qp = np.zeros(net.n, dtype=bool)          # robots whose command enters a row
    in_qp[net.source[row_on & (np.abs(gs).max(axis=1) > EPS_GRAD)]] = True
    in_qp[net.target[row_on & (np.abs(gt).max(axis=1) > EPS_GRAD)]] = True
    in_qp[net.source[single_on[:, 0]]] = True
    in_qp[net.target[single_on[:, 1]]] = True
    gp = terms.grad_phi
    norm = np.sqrt(np.einsum("ij,ij->i", gp, gp))
    pos_on = in_qp & (terms.modes == _CRITICAL) & (norm > EPS_GRAD)
    pos_a = gp / np.where(norm > EPS_GRAD, norm, 1.0)[:, None]               # eq. 6: â_φ
    u0 = saturate(terms.u_nom, vmax if uniform else speeds)[0]
    heading = np.arctan2(u0[:, 1], u0[:, 0])
    return CentralProblem(u0, gs, gt, b, row_on, pos_a, pos_on, in_qp, heading, int(sides),
                          speed, np.full(net.n, vmax) if uniform else speeds, net.source,
                          net.target, g, bound,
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




def central_scale(problem: CentralProblem, u: FloatArray) -> FloatArray:
    """Per-robot factors ``s`` (n,) that make the sampled joint condition hold exactly.

    Each live edge's bound ``g + dt·s·(∂g·x_c) + L dt² s² (‖u_s‖² + ‖u_t‖²) ≤ T_c`` is
    a quadratic in ``s`` that holds at ``s = 0`` when ``g ≤ T_c``; its largest root in
    ``[0, 1]`` is taken, and every robot of a connected group of edges in the problem
    gets the group's smallest (a joint row needs both its robots scaled alike). 1 for
    robots in no row.
    """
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
    _, r1, r2 = stable_roots(qa, qb, qc)
    # the larger root: r2 = 2c/(−b − √Δ) for b > 0, r1 = (−b + √Δ)/(2a) for b ≤ 0 and a > 0
    root = np.where(qb > 0, r2, np.where(qa > 0, r1, 1.0))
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
