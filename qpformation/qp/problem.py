"""Building each robot's QP safety filter apart from solving it (DESIGN §4).

Every robot ``i`` solves, from its local view only,

.. math::
    \\min_u \\tfrac12 \\|u - u_0\\|^2 \\quad\\text{s.t.}\\quad
    a_c\\cdot u \\le b_c \\;(\\text{its constraint rows}),\\quad
    \\hat a_\\phi\\cdot u \\le 0 \\;(\\text{CRITICAL, eq. 6}),

written as ``min ½ uᵀPu + qᵀu  s.t.  A u ≤ b`` with ``P = I`` and ``q = −u_0``. The
rows depend on ``FilterOptions.safety``:

``"paper"`` (the paper's continuous-time condition)
    ``u_0 = u_nom``, the SAFE law of eq. 3 (``−k∇φ``, plus the leader's estimated
    velocity with feedforward). A row ``∇g_c·u ≤ b_c`` (``ġ_c ≤ b_c``) for every
    active constraint on the robot (``g_c ≥ δ_c``): ``b_c = 0`` with the neighbour
    held still (``neighbour_motion="static"``); ``"estimate"`` subtracts the
    neighbour's own contribution, ``b_c = −∂g/∂q_source · v̂_source``; a violated
    constraint adds the recovery rate, ``b_c −= κ g_c``.

``"sampled"`` (safe for the sampled, saturated single integrator)
    Each constraint is shared by its two robots; each keeps the quadratic model of
    ``g`` for its own move doubled, the other held still,

    .. math:: Q(u) = \\hat g + 2\\,dt\\,\\nabla\\hat g\\cdot u + 2L\\,dt^2\\|u\\|^2 \\le
              T_c = \\min\\big(0, (1-\\gamma)\\hat g\\big) - \\epsilon_{num},

    with ``L`` the curvature bound of ``g`` (its joint Hessian in both robots'
    positions ``⪯ 2L I``; 2 for a range constraint, for which ``Q`` is exactly
    ``g(q_i + 2dt u, q̂_j)``), so for ``‖u‖ ≤ v`` the row

    .. math:: \\nabla\\hat g\\cdot u \\le b_c = \\frac{T_c - \\hat g}{2\\,dt} - L\\,dt\\,v^2

    implies it. A row enters only where it can bind within the speed disk
    (``b_c < ‖∇ĝ‖ v``); ``u_0`` is the SAFE law saturated to ``v`` by norm (the motion
    the law would make). With ``margin = ε`` a range constraint's ``ĝ`` is taken
    with radius ``r − ε``, a collision constraint's with ``ĝ + 2ε‖ê‖`` and the row
    ``∇ĝ·u + 2ε‖u‖`` (``Constraint.view_margin``; an obstacle's needs none). The
    filter then scales the solution back along its ray so that the exact condition
    holds (:func:`sampled_scale`); see :class:`~qpformation.QPSafetyFilter` for the
    guarantee.

The positivity row is eq. 6's bound ``∇φ·u ≤ 0`` (so ``φ̇ ≤ 0``) normalised to a
unit row ``â_φ = ∇φ/‖∇φ‖``, for CRITICAL robots that have a constraint row (in UNSAFE
the paper's eq. 4 ignores ``φ``). A robot with no row has nothing to filter: its
command is ``u_nom`` and no solver is called. There is no speed row: the robot model
saturates by norm, which keeps the direction of the command and keeps every row
with ``b_c ≥ 0`` (``a·(su) = s(a·u) ≤ s b ≤ b`` for ``s ∈ [0, 1]``).

Relaxation (never silent; :func:`relax`, applied by
:func:`~qpformation.qp.solve_batch`): first the positivity row becomes a penalty
``(w/2)(â_φ·u)²`` (a slack of weight ``w``), then the negative rates ``b_c < 0`` are
relaxed to ``0``, which ``u = 0`` always satisfies.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import InvalidInputError, InvalidTypeError
from ..laws import TeamTerms, team_terms
from ..model.modes import Mode
from ..model.network import Network
from .status import RowKind

__all__ = [
    "SAFETY",
    "FilterOptions",
    "QPBatch",
    "QPProblem",
    "RowPlan",
    "SampledRows",
    "assemble",
    "build",
    "build_batch",
    "check_sampled_scope",
    "relax",
    "relax_positivity",
    "relax_rates",
    "row_plan",
    "GIVE_RECOVERY",
    "ROUNDOFF",
    "rounding_margin",
    "sampled_bound",
    "sampled_scale",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: The two conditions a filter can enforce (see the module docstring).
SAFETY = ("paper", "sampled")
_EPS_GRAD = 1e-12
#: ``ε_num`` [constraint units]: the sampled bound keeps ``g ≤ −ε_num`` after a step, so
#: floating-point rounding cannot carry ``g`` above 0.
NUMERIC_MARGIN = 1e-10
_CRITICAL = int(Mode.CRITICAL)   # a plain int: comparing an array with an IntEnum is slow
_CONSTRAINT = int(RowKind.CONSTRAINT)
_POSITIVITY = int(RowKind.POSITIVITY)


@dataclass(frozen=True)
class FilterOptions:
    """How each robot's QP is built (see the module docstring).

    Parameters
    ----------
    gain : float
        ``k`` [1/s] of the SAFE law (eq. 3).
    safety : {"paper", "sampled"}
        The paper's ``ġ ≤ 0`` on active constraints, or the sampled-time condition.
    gamma : float
        ``γ ∈ (0, 1]`` of the sampled condition ``g(k+1) ≤ (1−γ)g(k)``
        [dimensionless].
    margin : float
        ``ε ≥ 0`` [m]: with ``safety="sampled"``, range constraints are kept with
        radius ``r − ε`` in each robot's view.
    give : float
        ``≥ 0`` [m]: with ``safety="sampled"``, the keeper (target) of a range
        constraint holds it with radius ``r − give`` (its constant adds to the
        margin's), leaving its source ``give`` of play
        (:meth:`~qpformation.Constraint.give_margin`).
    neighbour_motion : {"static", "estimate"}
        ``"static"``: ``b_c = 0`` (neighbour held still, the paper's ``ġ ≤ 0``).
        ``"estimate"``: ``b_c = −∂g/∂q_source · v̂_source``. ``safety="paper"`` only.
    recovery_rate : float
        ``κ`` [1/s]: a violated constraint gets ``b_c −= κ g_c`` (``safety="paper"``).
    feedforward : bool
        Add the leader's estimated velocity to ``u_nom`` (§III).
    slack_weight : float
        ``w`` [dimensionless] of the positivity slack when the QP is relaxed.
    """

    gain: float = 1.0
    safety: str = "paper"
    gamma: float = 0.5
    margin: float = 0.0
    neighbour_motion: str = "static"
    recovery_rate: float = 1.0
    feedforward: bool = False
    slack_weight: float = 1e4
    give: float = 0.0

    def __post_init__(self) -> None:
        v.real(self.gain, "gain", positive=True)
        v.real(self.recovery_rate, "recovery_rate", nonnegative=True)
        v.real(self.slack_weight, "slack_weight", positive=True)
        v.real(self.margin, "margin", nonnegative=True)
        v.real(self.give, "give", nonnegative=True)
        gm = v.real(self.gamma, "gamma", positive=True)
        if gm > 1:
            raise InvalidInputError(f"gamma (γ) must be in (0, 1], got {gm}")
        if not isinstance(self.feedforward, bool):
            raise InvalidTypeError(f"feedforward must be a bool, got {self.feedforward!r}")
        if self.safety not in SAFETY:
            raise InvalidInputError(f"safety must be 'paper' or 'sampled', got {self.safety!r}")
        if self.neighbour_motion not in ("static", "estimate"):
            raise InvalidInputError("neighbour_motion must be 'static' or 'estimate', got "
                                    f"{self.neighbour_motion!r}")
        if self.safety == "sampled" and self.neighbour_motion != "static":
            raise InvalidInputError(
                "neighbour_motion='estimate' applies to safety='paper' only: the sampled "
                "rows share each constraint between its two robots instead")
        if self.safety == "paper" and self.margin > 0:
            raise InvalidInputError("margin applies to safety='sampled' only")
        if self.safety == "paper" and self.give > 0:
            raise InvalidInputError("give applies to safety='sampled' only")


@dataclass(frozen=True)
class QPProblem:
    """One robot's QP ``min ½ uᵀPu + qᵀu  s.t.  A u ≤ b`` (inspectable).

    Attributes
    ----------
    robot : str
        The robot that solves it.
    P : ndarray (2, 2)
        Hessian [dimensionless] (identity unless the positivity row was relaxed).
    q : ndarray (2,)
        Linear term ``−u_0`` [m/s].
    A : ndarray (r, 2)
        Row normals (constraint rows: ``∂g/∂q_robot`` [constraint units / m]).
    b : ndarray (r,)
        Right-hand sides [constraint units / s].
    kinds : ndarray of int8 (r,)
        :class:`~qpformation.qp.RowKind` of each row.
    edges : ndarray of int (r,)
        Constraint-edge column of each constraint row (-1 for the others).
    labels : tuple of str
        A name per row (``"R2->R1"``; ``"R2->R1 (source)"`` for the source's share
        of a sampled constraint; ``"positivity"``).
    mode : int
        The robot's :class:`~qpformation.Mode`.
    u_nom : ndarray (2,)
        The nominal ``u_0`` the robot projects [m/s].
    relaxed : str
        ``"none"``, ``"positivity"`` or ``"rates"`` (see :func:`relax`).
    slack_weight : float
        ``w`` of the positivity slack when relaxed.
    build_time : float
        Wall time [s] :func:`build` took (0 when built otherwise).
    """

    robot: str
    P: FloatArray
    q: FloatArray
    A: FloatArray
    b: FloatArray
    kinds: NDArray[np.int8]
    edges: IntArray
    labels: tuple[str, ...]
    mode: int
    u_nom: FloatArray
    relaxed: str = "none"
    slack_weight: float = field(default=1e4, repr=False)
    build_time: float = field(default=0.0, repr=False, compare=False)

    @property
    def rows(self) -> int:
        """Number of rows ``r``."""
        return int(len(self.b))

    def objective(self, u: Any) -> float:
        """``½ uᵀPu + qᵀu`` at ``u`` (2,)."""
        x = np.asarray(u, dtype=float)
        return float(0.5 * x @ self.P @ x + self.q @ x)

    def row_labels(self, mask: Any) -> tuple[str, ...]:
        """Labels of the rows selected by a boolean mask (r,)."""
        return tuple(lab for lab, m in zip(self.labels, np.asarray(mask)) if m)


def relax_positivity(P: FloatArray | None, gx: FloatArray, gy: FloatArray, h: FloatArray,
                     kinds: NDArray[np.int8], weight: float
                     ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Rows (k, g) with the positivity row turned into the penalty ``(w/2)(â_φ·u)²``.

    Returns ``(P, gx, gy, h)``: ``P ← P + w â_φ â_φᵀ`` (k, 2, 2) and the positivity
    slot made padding (``0·u ≤ 1``). Where the hard rows force ``â_φ·u > 0`` (the only
    case it is used) this is the slack formulation ``min ½‖u−u_0‖² + (w/2)s²``,
    ``â_φ·u ≤ s``.
    """
    k = len(h)
    pos = kinds == _POSITIVITY
    ax = np.where(pos, gx, 0.0).sum(axis=1)
    ay = np.where(pos, gy, 0.0).sum(axis=1)
    base = np.broadcast_to(np.eye(2), (k, 2, 2)) if P is None else P
    Pr = base + weight * np.stack([np.stack([ax * ax, ax * ay], -1),
                                   np.stack([ax * ay, ay * ay], -1)], -2)
    return Pr, np.where(pos, 0.0, gx), np.where(pos, 0.0, gy), np.where(pos, 1.0, h)


def relax_rates(h: FloatArray, kinds: NDArray[np.int8]) -> FloatArray:
    """Right-hand sides (k, g), every negative constraint rate raised to 0 (``u = 0`` feasible)."""
    return np.where(kinds == _CONSTRAINT, np.maximum(h, 0.0), h)


def relax(problem: QPProblem, level: str) -> QPProblem:
    """The problem with its positivity row or its rates relaxed (as the solve does).

    Parameters
    ----------
    problem : QPProblem
    level : {"positivity", "rates"}
        ``"positivity"``: :func:`relax_positivity`, the row removed.
        ``"rates"``: :func:`relax_rates` (positivity kept hard).
    """
    kinds = problem.kinds[None]
    if level == "positivity":
        pos = problem.kinds == _POSITIVITY
        if not pos.any():
            return replace(problem, relaxed="positivity")
        P, _, _, _ = relax_positivity(problem.P[None], problem.A[None, :, 0],
                                      problem.A[None, :, 1], problem.b[None], kinds,
                                      problem.slack_weight)
        keep = ~pos
        return replace(problem, P=P[0], A=problem.A[keep], b=problem.b[keep],
                       kinds=problem.kinds[keep], edges=problem.edges[keep],
                       labels=tuple(lab for lab, k in zip(problem.labels, keep) if k),
                       relaxed="positivity")
    if level == "rates":
        return replace(problem, b=relax_rates(problem.b[None], kinds)[0], relaxed="rates")
    raise InvalidInputError(f"relax: level must be 'positivity' or 'rates', got {level!r}")


@dataclass(frozen=True)
class SampledRows:
    """What the sampled filter's scale-back needs of each constraint row (k, g).

    Attributes
    ----------
    bound : ndarray (k, g)
        ``T_c`` (``+inf`` on rows that are not constraint rows).
    curvature : ndarray (k, g)
        ``L`` of the row's constraint.
    dt : float
        Control period [s].
    grad_error : ndarray (k, g) or None
        ``λ`` of the row (:class:`RowPlan`): the scale-back keeps ``∇ĝ·x + λ‖x‖``.
    """

    bound: FloatArray
    curvature: FloatArray
    dt: float
    grad_error: FloatArray | None = None


@dataclass(frozen=True)
class QPBatch:
    """The QPs of several robots, padded to a common number of rows ``g``.

    Constraint rows come first, then padding (``0·u ≤ 1``, never active), and the
    last slot is the positivity row (or padding). Rows are kept by their components
    (``gx``, ``gy``), the form the exact backend works on.

    Attributes
    ----------
    rows_of : ndarray of int (k,)
        Network row of each robot in the batch.
    u_nom : ndarray (k, 2)
        The nominal ``u_0`` each robot projects [m/s].
    gx, gy : ndarray (k, g)
        Row normals' components.
    h : ndarray (k, g)
        Right-hand sides.
    kinds : ndarray of int8 (k, g)
        :class:`~qpformation.qp.RowKind` values.
    edges : ndarray of int (k, g)
        Constraint-edge column of constraint rows (-1 otherwise).
    gval : ndarray (k, g)
        ``g`` of each constraint row's edge in the robot's view (with the sampled
        filter's margin), 0 elsewhere [constraint units].
    source_side : ndarray of bool (k, g) or None
        The row is the source's share of a constraint (sampled filter); None: no row
        is.
    modes : ndarray of int8 (k,)
    P : ndarray (k, 2, 2) or None
        Hessians; None is the identity.
    sampled : SampledRows or None
        The sampled condition's data (``safety="sampled"``).
    counts : ndarray of int (k,) or None
        Constraint rows of each robot (the slots before the last); None: counted from
        ``kinds`` when asked (:meth:`constraint_counts`).
    """

    rows_of: IntArray
    u_nom: FloatArray
    gx: FloatArray
    gy: FloatArray
    h: FloatArray
    kinds: NDArray[np.int8]
    edges: IntArray
    gval: FloatArray
    source_side: NDArray[np.bool_] | None
    modes: NDArray[np.int8]
    P: FloatArray | None = None
    sampled: SampledRows | None = None
    counts: IntArray | None = None

    @property
    def size(self) -> int:
        """Number of robots ``k`` in the batch."""
        return int(len(self.rows_of))

    @property
    def q(self) -> FloatArray:
        """Linear terms ``−u_0`` (k, 2) [m/s]."""
        return -self.u_nom

    @property
    def A(self) -> FloatArray:
        """Rows (k, g, 2)."""
        return np.stack([self.gx, self.gy], axis=-1)

    @property
    def b(self) -> FloatArray:
        """Right-hand sides (k, g)."""
        return self.h

    @property
    def Pfull(self) -> FloatArray:
        """Hessians (k, 2, 2), the identity where ``P`` is None."""
        return np.broadcast_to(np.eye(2), (self.size, 2, 2)) if self.P is None else self.P

    def constraint_counts(self) -> IntArray:
        """Constraint rows of each robot (k,): the rows before the last slot."""
        if self.counts is not None:
            return self.counts
        return np.asarray((self.kinds[:, :-1] >= 0).sum(axis=1), dtype=np.intp)

    def row_counts(self) -> IntArray:
        """Rows (constraint and positivity) of each robot (k,)."""
        return np.asarray(self.constraint_counts() + (self.kinds[:, -1] >= 0), dtype=np.intp)

    def nearest_dual(self, z: FloatArray) -> FloatArray:
        """The dual (k,) of each robot's constraint row with the largest ``g``.

        The nearest boundary, as eq. 5's ``g*`` (the first such row on ties); 0 where a
        robot has no constraint row. ``g`` is the edge's value in the robot's view
        (:attr:`gval`).
        """
        k, width = self.h.shape
        if width == 2:                                     # one constraint slot at most
            return np.where(self.kinds[:, 0] == _CONSTRAINT, z[:, 0], 0.0)
        gr = np.where(self.kinds == _CONSTRAINT, self.gval, -np.inf)
        return np.asarray(z[np.arange(k), np.argmax(gr, axis=1)])

    def problem(self, j: int, network: Network, slack_weight: float = 1e4) -> QPProblem:
        """Robot ``j`` of the batch as a :class:`QPProblem` (padding dropped)."""
        keep = self.kinds[j] >= 0
        edges = self.edges[j][keep]
        kinds = self.kinds[j][keep]
        side = (np.zeros(len(edges), dtype=bool) if self.source_side is None
                else self.source_side[j][keep])
        named = []
        for e, kd, s in zip(edges, kinds, side):
            if kd == _CONSTRAINT:
                lab = network.constraints[int(e)].label
                named.append(f"{lab} (source)" if s else lab)
            elif kd == _POSITIVITY:
                named.append("positivity")
            else:
                named.append("row")
        A = np.stack([self.gx[j][keep], self.gy[j][keep]], axis=-1)
        return QPProblem(network.robots[int(self.rows_of[j])], self.Pfull[j].copy(),
                         -self.u_nom[j], A, self.h[j][keep].copy(), kinds, edges,
                         tuple(named), int(self.modes[j]), self.u_nom[j].copy(),
                         slack_weight=slack_weight)


@dataclass(frozen=True)
class RowPlan:
    """What the rows of a network need step after step (computed once per network).

    Attributes
    ----------
    keeper : ndarray of int (c,)
        The robot that keeps each candidate row: the ``m`` edges' targets, then
        (``"sampled"``) their sources (candidate ``m + e``).
    order : ndarray of int (c,)
        The candidates sorted (stably) by keeper.
    curvature : ndarray (c,) or None
        ``L`` of each candidate's constraint (``"sampled"``).
    margin_g : ndarray (c,) or None
        What the margin adds to each candidate's ``ĝ``, its constant part
        (:meth:`~qpformation.Constraint.view_margin`: ``2rε − ε²`` for a range
        constraint, whose radius it shrinks to ``r − ε``), and on the keepers' side
        the give's (:meth:`~qpformation.Constraint.give_margin`) [constraint units]
        (``"sampled"`` with ``margin > 0`` or ``give > 0``).
    margin_slope, margin_offset : ndarray (c,) or None
        Its part that grows with the view: ``slope·√max(offset − ĝ, 0)`` (``2ε‖ê‖`` for a
        collision constraint, ``‖ê‖² = d² − ĝ``); None where every slope is 0.
    grad_error : ndarray (c,) or None
        ``λ``: a bound on ``‖∇g − ∇ĝ‖`` from the view error [constraint units / m]; the
        row keeps ``∇ĝ·u + λ‖u‖`` (``2ε`` for a collision constraint); None where every
        ``λ`` is 0.
    live : ndarray of bool (c,) or None
        Which candidates can be rows: not the source side of a constraint of one
        robot (:attr:`~qpformation.Constraint.unary`), which is its target side
        (``"sampled"``; None: all).
    give_g : ndarray (c,) or None
        The give's part of ``margin_g``, ``c ≥ 0`` on the keepers' side, 0 elsewhere
        [constraint units] (``give > 0``; None otherwise): the keeper's recovery bound
        (:func:`sampled_bound`) needs it apart.
    """

    keeper: IntArray
    order: IntArray
    curvature: FloatArray | None = None
    margin_g: FloatArray | None = None
    live: NDArray[np.bool_] | None = None
    margin_slope: FloatArray | None = None
    margin_offset: FloatArray | None = None
    grad_error: FloatArray | None = None
    give_g: FloatArray | None = None


def row_plan(network: Network, opts: FilterOptions) -> RowPlan:
    """The :class:`RowPlan` of a network under ``opts`` (cached by the filter per network)."""
    if opts.safety == "paper":
        keeper = network.target
        return RowPlan(keeper, np.argsort(keeper, kind="stable"))
    keeper = np.concatenate([network.target, network.source])
    margin_g = slope = offset = lam = give = None
    if opts.margin > 0:
        eps = opts.margin
        vm = np.array([_view_margin(c, eps) for c in network.constraints],
                      dtype=float).reshape(-1, 4)
        margin_g = np.tile(vm[:, 0], 2)
        if vm[:, 1].any():
            slope, offset = np.tile(vm[:, 1], 2), np.tile(vm[:, 2], 2)
        if vm[:, 3].any():
            lam = np.tile(vm[:, 3], 2)
    if opts.give > 0:                        # the keepers' side: candidates 0 .. m − 1
        give = np.zeros(2 * network.m)
        give[:network.m] = [c.give_margin(opts.give) for c in network.constraints]
        margin_g = give.copy() if margin_g is None else margin_g + give
    unary = np.array([c.unary for c in network.constraints], dtype=bool)
    live = np.concatenate([np.ones(network.m, dtype=bool), ~unary]) if unary.any() else None
    return RowPlan(keeper, np.argsort(keeper, kind="stable"), np.tile(network.curvature, 2),
                   margin_g, live, slope, offset, lam, give)


def _view_margin(c: Any, eps: float) -> tuple[float, float, float, float]:
    """``c.view_margin(eps)`` as four numbers, else an error naming the constraint."""
    vm = c.view_margin(eps)
    if vm is None:
        raise InvalidInputError(
            f"margin={eps}: constraint {c.label} ({type(c).__name__}) does not say how a "
            "view error changes its g (Constraint.view_margin); the margin applies to "
            "range, obstacle and collision constraints")
    return (float(vm.constant), float(vm.slope), float(vm.offset), float(vm.gradient))


def _pack(keeper: IntArray, chosen: IntArray, robots: IntArray, n: int, every: bool
          ) -> tuple[IntArray, IntArray, IntArray, IntArray, int]:
    """Slots of the chosen candidates: ``(chosen, slot, rank, counts, width)``."""
    k = len(robots)
    slot_of = np.full(n, -1, dtype=np.intp)
    slot_of[robots] = np.arange(k)
    slot = slot_of[keeper[chosen]]
    if not every:
        keep = slot >= 0
        chosen, slot = chosen[keep], slot[keep]
    counts = np.bincount(slot, minlength=k)
    rank = np.arange(len(chosen)) - (np.cumsum(counts) - counts)[slot]
    width = (int(counts.max()) if len(chosen) else 0) + 1
    return chosen, slot, rank, counts, width


def assemble(network: Network, terms: TeamTerms, opts: FilterOptions, views: Any = None,
             dt: float | None = None, robots: IntArray | None = None,
             plan: RowPlan | None = None) -> QPBatch:
    """The rows of one step (see the module docstring), packed into a :class:`QPBatch`.

    Parameters
    ----------
    network : Network
    terms : TeamTerms
        From :func:`~qpformation.laws.team_terms` (the same terms the closed-form law
        uses).
    opts : FilterOptions
    views : Views, optional
        Needed by ``"estimate"`` (``source_velocity``) and by ``"sampled"``
        (``own`` and ``target``, each source's view of its target).
    dt : float, optional
        Control period [s]; required by ``"sampled"``.
    robots : ndarray of int, optional
        Network rows to build, increasing (default: every robot that has a row).
    plan : RowPlan, optional
        :func:`row_plan` of the network, to skip its per-network work every step.
    """
    net = network
    m = net.m
    if plan is None:
        plan = row_plan(net, opts)
    order, keeper = plan.order, plan.keeper
    sampled = None
    if opts.safety == "paper":
        gval = terms.g
        nx, ny = terms.grad_target[:, 0], terms.grad_target[:, 1]
        rate = np.zeros(m)
        if (opts.neighbour_motion == "estimate" and views is not None
                and views.source_velocity is not None):
            # ġ = ∂g/∂q_t·u + ∂g/∂q_s·v̂_s ≤ 0  ⇔  ∂g/∂q_t·u ≤ −∂g/∂q_s·v̂_s
            rate = -np.einsum("ij,ij->i", terms.grad_source, views.source_velocity)
        if opts.recovery_rate > 0:
            rate = rate - opts.recovery_rate * np.maximum(terms.g, 0.0)       # ġ ≤ −κ g
        include = terms.active
        if robots is None:
            robots = np.flatnonzero(terms.modes)          # every robot with an active edge
            every = True
        else:
            every = False
        u0 = terms.u_nom
    else:
        if dt is None or views is None or views.target is None:
            raise InvalidInputError("the sampled rows need dt and views with each "
                                    "source's view of its target (Views.target)")
        own = views.own
        g_s, grad_ss, grad_st = net.evaluate(own[net.source], views.target)
        gval = np.concatenate([terms.g, g_s])
        nx = np.concatenate([terms.grad_target[:, 0], grad_ss[:, 0]])
        ny = np.concatenate([terms.grad_target[:, 1], grad_ss[:, 1]])
        if plan.margin_g is not None:
            extra = plan.margin_g                                          # range: r − ε
            if plan.margin_slope is not None and plan.margin_offset is not None:
                ehat = np.sqrt(np.maximum(plan.margin_offset - gval, 0.0))  # ‖ê‖ = √(d² − ĝ)
                extra = extra + plan.margin_slope * ehat                   # collision: 2ε‖ê‖
            gval = gval + extra
        curv = plan.curvature if plan.curvature is not None else np.tile(net.curvature, 2)
        vmax = net.max_speed
        norm = np.sqrt(nx * nx + ny * ny)
        eps = rounding_margin(
            own, views, net, norm,
            np.concatenate([terms.grad_source, grad_st]), curv, float(dt), vmax)
        bound = sampled_bound(gval, opts.gamma, eps, plan.give_g, norm, plan.grad_error,
                              curv, float(dt), vmax)
        rate = (bound - gval) / (2.0 * dt) - curv * dt * vmax * vmax
        if plan.grad_error is not None:
            rate = rate - plan.grad_error * vmax             # ∇ĝ·u + λ‖u‖ ≤ ∇ĝ·u + λv
        include = rate < norm * vmax                                # can bind within v
        if plan.live is not None:
            include &= plan.live                      # a one-robot constraint: one row
        every = robots is None
        if robots is None:
            hit = np.zeros(net.n, dtype=bool)
            hit[keeper[include]] = True
            robots = np.flatnonzero(hit)
        speed = np.sqrt(np.einsum("ij,ij->i", terms.u_nom, terms.u_nom))
        u0 = terms.u_nom * np.minimum(1.0, vmax / np.maximum(speed, 1e-300))[:, None]
        sampled = (bound, curv, plan.grad_error)
    chosen = order[include[order]]
    chosen, slot, rank, counts, width = _pack(keeper, chosen, robots, net.n, every)
    k = len(robots)
    gx = np.zeros((k, width))
    gy = np.zeros((k, width))
    h = np.ones((k, width))                                   # padding: 0·u ≤ 1
    kinds = np.full((k, width), int(RowKind.PADDING), dtype=np.int8)
    edges = np.full((k, width), -1, dtype=np.intp)
    gx[slot, rank] = nx[chosen]                               # the constraint rows
    gy[slot, rank] = ny[chosen]
    h[slot, rank] = rate[chosen]
    kinds[slot, rank] = _CONSTRAINT
    edges[slot, rank] = chosen % m if m else chosen
    side = None
    if opts.safety == "sampled":
        side = np.zeros((k, width), dtype=bool)
        side[slot, rank] = chosen >= m
    modes = terms.modes[robots]
    gp = terms.grad_phi[robots]
    norm = np.sqrt(np.einsum("ij,ij->i", gp, gp))
    pos = (modes == _CRITICAL) & (norm > _EPS_GRAD) & (counts > 0)
    scale = pos / np.where(pos, norm, 1.0)
    last = width - 1
    gx[:, last] = gp[:, 0] * scale                            # eq. 6: â_φ·u ≤ 0
    gy[:, last] = gp[:, 1] * scale
    h[:, last] = ~pos
    kinds[pos, last] = _POSITIVITY                 # the last slot is padding otherwise
    rows_sampled = None
    gfull = np.zeros((k, width))
    gfull[slot, rank] = gval[chosen]
    if sampled is not None:
        bnd = np.full((k, width), np.inf)
        cv = np.zeros((k, width))
        bnd[slot, rank] = sampled[0][chosen]
        cv[slot, rank] = sampled[1][chosen]
        lam = None
        if sampled[2] is not None:
            lam = np.zeros((k, width))
            lam[slot, rank] = sampled[2][chosen]
        rows_sampled = SampledRows(bnd, cv, float(dt), lam)  # type: ignore[arg-type]
    return QPBatch(np.asarray(robots, dtype=np.intp), u0[robots], gx, gy, h, kinds, edges,
                   gfull, side, modes, None, rows_sampled, counts)


#: The unit roundoff of float64 [dimensionless].
ROUNDOFF = 2.0 ** -53


def rounding_margin(own: FloatArray, views: Any, network: Network, grad: FloatArray,
                    grad_other: FloatArray, curvature: FloatArray, dt: float,
                    vmax: float) -> float | FloatArray:
    """``ε_num`` of each sampled row [constraint units]: what rounding can add to ``g``.

    A robot's next position ``q + dt·a`` is rounded to the nearest float64, an error
    of at most ``u·|q + dt·a|`` per coordinate (``u = 2⁻⁵³``, :data:`ROUNDOFF`), which
    moves ``g`` by up to ``‖∇g‖`` times it for each of the row's two robots (``∇g``
    taken anywhere along the step: its change over the step is bounded through the
    curvature and, for the concave kinds, ``2``). So the row keeps ``g ≤ −ε_num`` with

    .. math:: \\epsilon_{num} = \\max\\big(10^{-10},\\;
              8u\\,(M + 2\\,dt\\,v)\\,(\\|\\nabla_i \\hat g\\| + \\|\\nabla_j \\hat g\\|
              + 4\\,dt\\,v\\,(L + 2))\\big),

    ``M`` the largest coordinate magnitude of the row's two robots [m]: the constant
    :data:`NUMERIC_MARGIN` near the origin (every shipped experiment), a bound that
    grows with the coordinates far from it (UTM-like coordinates), so the guarantee
    holds at any offset. One number for the whole team where no row needs more than
    :data:`NUMERIC_MARGIN` (checked with the team's largest coordinate and gradient),
    else one per row.

    Parameters
    ----------
    own : ndarray (n, 2)
        Own positions [m].
    views : Views
        With ``source`` and ``target`` (the rows' other robots) [m].
    network : Network
    grad, grad_other : ndarray (2m,)/(2m, 2)
        ``‖∇ĝ‖`` of each candidate row w.r.t. its keeper (norms), and ``∇ĝ`` w.r.t. the
        row's other robot (vectors) [constraint units / m].
    curvature : ndarray (2m,)
        ``L`` of each candidate [dimensionless].
    dt, vmax : float
        Control period [s] and speed limit [m/s].
    """
    if not len(grad):
        return NUMERIC_MARGIN
    other = np.sqrt(np.einsum("ij,ij->i", grad_other, grad_other))
    reach = 2.0 * dt * vmax
    growth = 4.0 * dt * vmax * (curvature + 2.0)
    coords = max(float(np.abs(own).max(initial=0.0)), float(np.abs(views.source).max(initial=0.0)),
                 float(np.abs(views.target).max(initial=0.0)))
    worst = 8.0 * ROUNDOFF * (coords + reach) * float((grad + other + growth).max())
    if worst <= NUMERIC_MARGIN:
        return NUMERIC_MARGIN
    m = network.m
    pos_t = np.abs(own[network.target]).max(axis=1)
    pos_s = np.abs(own[network.source]).max(axis=1)
    seen_s = np.abs(views.source).max(axis=1)
    seen_t = np.abs(views.target).max(axis=1)
    M = np.concatenate([np.maximum(pos_t, seen_s), np.maximum(pos_s, seen_t)])[:2 * m]
    return np.maximum(NUMERIC_MARGIN, 8.0 * ROUNDOFF * (M + reach) * (grad + other + growth))


#: ``θ``: the share of its largest one-step decrease a keeper in recovery of its give
#: is asked for (:func:`sampled_bound`).
GIVE_RECOVERY = 0.5


def sampled_bound(gval: FloatArray, gamma: float, eps: float | FloatArray,
                  give: FloatArray | None = None, grad: FloatArray | None = None,
                  grad_error: FloatArray | None = None, curvature: FloatArray | None = None,
                  dt: float = 0.0, vmax: float = 0.0) -> FloatArray:
    """``T_c`` of each sampled row: ``min(0, (1−γ)ĝ) − ε_num``, and a keeper's give in recovery.

    The rows keep ``ĝ + 2dt ∇ĝ·u + 2L dt²‖u‖² ≤ T_c``. A keeper's row with a give
    ``c > 0`` (``ĝ`` here includes it) whose view lies beyond its tightened limit by
    more than one step can undo would, with the plain bound, ask for the impossible
    and freeze the keeper (its scale-back finds no ``s``). There the bound is

    .. math:: T_c' = \\max\\Big(T_c,\\; \\min\\big(\\hat g - \\theta D,\\;
              c + \\min(0, (1-\\gamma)(\\hat g - c)) - \\epsilon_{num}\\big)\\Big),

    ``D = 2dt·v(‖∇ĝ‖ − λ) − 2L dt²v²`` the largest decrease of the row's quadratic model
    in one step (moving along ``−∇ĝ`` at the speed limit) and ``θ`` =
    :data:`GIVE_RECOVERY`: the keeper is asked to close in at half the rate it can,
    which it can always do, and never less than the row without its give asks, so
    ``T_c' − c`` is at most that row's ``T_c`` and the sampled theorem holds as it does
    without give (``docs/design.md``, the give).
    """
    bound = np.minimum(0.0, (1.0 - gamma) * gval) - eps
    if give is None or grad is None or curvature is None:
        return np.asarray(bound)
    lam = 0.0 if grad_error is None else grad_error
    decrease = 2.0 * dt * vmax * (grad - lam) - 2.0 * curvature * dt * dt * vmax * vmax
    plain = give + np.minimum(0.0, (1.0 - gamma) * (gval - give)) - eps
    recovery = np.minimum(gval - GIVE_RECOVERY * np.maximum(decrease, 0.0), plain)
    return np.asarray(np.where(give > 0, np.maximum(bound, recovery), bound))


def sampled_scale(batch: QPBatch, x: FloatArray) -> FloatArray:
    """The largest ``s ∈ [0, 1]`` (k,) for which ``s·x`` keeps every sampled condition.

    For each constraint row, with ``a = ∇ĝ·x`` (``+ λ‖x‖`` with a margin's gradient
    term, :class:`RowPlan`) and ``w = ‖x‖²``, the bound
    ``ĝ + 2dt·s·a + 2L·dt²·s²·w ≤ T_c`` (exact for a range constraint) holds on an
    interval of ``s``: ``[0, s⁺]`` where ``ĝ ≤ T_c`` (then ``s = 0`` always works), and
    ``[s⁻, s⁺]`` away from 0 where the view already breaks the condition (noise) and
    moving along ``x`` restores it. ``s`` is the largest point of the intersection of the
    rows' intervals and ``[0, 1]``; where that is empty, 0: the robot stands still.
    """
    rows = batch.sampled
    if rows is None:
        raise InvalidInputError("sampled_scale needs a batch built with safety='sampled'")
    dt = rows.dt
    con = batch.kinds == _CONSTRAINT
    a = batch.gx * x[:, 0:1] + batch.gy * x[:, 1:2]
    w = np.einsum("ij,ij->i", x, x)[:, None]
    if rows.grad_error is not None:
        a = a + rows.grad_error * np.sqrt(w)                 # ∇ĝ·x + λ‖x‖
    qa = 2.0 * rows.curvature * dt * dt * w
    qb = 2.0 * dt * a
    qc = np.where(con, batch.gval - rows.bound, -1.0)
    disc = qb * qb - 4.0 * qa * qc
    real = disc >= 0.0
    root = np.sqrt(np.where(real, disc, 0.0))
    # the two roots in forms that do not cancel: s± = (−b ± √Δ)/(2a) = 2c/(−b ∓ √Δ)
    big = np.where(qb > 0, -qb - root, -qb + root)          # −b ∓ √Δ, the larger in size
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = np.where(qa > 0, big / (2.0 * qa), np.where(qb != 0, -qc / qb, np.inf))
        r2 = np.where(big != 0, 2.0 * qc / big, 0.0)      # big = 0: a double root at 0
    lo_root, hi_root = np.minimum(r1, r2), np.maximum(r1, r2)
    linear = qa <= 0.0                                       # x = 0 or L = 0: b s + c ≤ 0
    lin_hi = np.where(qb > 0, -qc / np.where(qb > 0, qb, 1.0), np.where(qc <= 0, np.inf, -np.inf))
    lin_lo = np.where(qb < 0, -qc / np.where(qb < 0, qb, 1.0), np.where(qc <= 0, 0.0, np.inf))
    lo = np.where(linear, np.where(qb > 0, 0.0, lin_lo), np.where(qc <= 0, 0.0, lo_root))
    hi = np.where(linear, np.where(qb < 0, np.inf, lin_hi), hi_root)
    lo = np.where(real | linear, lo, np.inf)                 # no real root: never holds
    lo = np.where(con, lo, 0.0)
    hi = np.where(con, hi, np.inf)
    low = lo.max(axis=1) if lo.shape[1] else np.zeros(len(x))
    high = np.minimum(hi.min(axis=1) if hi.shape[1] else np.ones(len(x)), 1.0)
    out: FloatArray = np.where(low <= high, high, 0.0)
    return np.maximum(out, 0.0)


def check_sampled_scope(network: Network, who: str) -> None:
    """Refuse what the sampled-time guarantee does not cover, naming the culprit.

    ``who`` names the controller in the message (``"QPSafetyFilter"``...). The
    guarantee is for :class:`~qpformation.SingleIntegrator` robots and constraints with
    a curvature bound (docs/design.md §5).
    """
    if network.model != "SingleIntegrator":
        raise InvalidInputError(
            f"{who}(safety='sampled') guarantees g <= 0 for SingleIntegrator robots only, "
            f"not {network.model}: a {network.model}'s reference point moves along an arc "
            "within a step, not along dt·u, so the sampled rows do not bound its next "
            "position")
    unknown = np.flatnonzero(~np.isfinite(network.curvature))
    if len(unknown):
        c = network.constraints[int(unknown[0])]
        raise InvalidInputError(
            f"{who}(safety='sampled'): constraint {c.label} has no curvature bound; give "
            "ConvexConstraint(..., curvature=L) with ∇²g ⪯ L·I")


def _options(kw: dict[str, Any]) -> FilterOptions:
    try:
        return FilterOptions(**kw)
    except TypeError as exc:
        raise InvalidInputError(f"qp.build: {exc}") from None


def build_batch(network: Network, views: Any, dt: float | None = None, **options: Any
                ) -> QPBatch:
    """Every robot's QP of one step, padded into a :class:`QPBatch`.

    Parameters
    ----------
    network : Network
    views : Views
        The robots' local views.
    dt : float, optional
        Control period [s] (``safety="sampled"``).
    **options
        Fields of :class:`FilterOptions`.
    """
    opts = _options(options)
    terms = team_terms(network, views, opts.gain, opts.feedforward)
    return assemble(network, terms, opts, views, dt, np.arange(network.n))


def build(network: Network, views: Any, robot: str | int, dt: float | None = None,
          **options: Any) -> QPProblem:
    """One robot's QP of one step (DESIGN §4), built from its local view.

    Parameters
    ----------
    network : Network
    views : Views
        The robots' local views (only ``robot``'s rows enter its problem).
    robot : str or int
        The robot, by name or row.
    dt : float, optional
        Control period [s] (``safety="sampled"``).
    **options
        Fields of :class:`FilterOptions` (``gain``, ``safety``, ``gamma``,
        ``margin``, ``give``, ``neighbour_motion``, ``recovery_rate``, ``feedforward``,
        ``slack_weight``).

    Returns
    -------
    QPProblem
    """
    t0 = time.perf_counter()
    opts = _options(options)
    if isinstance(robot, str):
        i = network.index(robot)
    elif isinstance(robot, (int, np.integer)) and not isinstance(robot, bool):
        i = int(robot)
        if not 0 <= i < network.n:
            raise InvalidInputError(f"qp.build: robot row {i} out of range 0..{network.n - 1}")
    else:
        raise InvalidTypeError(f"qp.build: robot must be a name or a row, got {robot!r}")
    terms = team_terms(network, views, opts.gain, opts.feedforward)
    batch = assemble(network, terms, opts, views, dt, np.array([i], dtype=np.intp))
    prob = batch.problem(0, network, opts.slack_weight)
    return replace(prob, build_time=time.perf_counter() - t0)
