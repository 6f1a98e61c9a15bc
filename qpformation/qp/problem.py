"""Building each robot's QP safety filter apart from solving it.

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

``"sampled"`` (safe in sampled time, for every model that gives its kinematics)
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
    guarantee. A robot that turns (a unicycle, a car) keeps the same rows with
    ``λ → λ + (‖∇ĝ‖ + λ)ρ`` and ``L → L(1 + ρ)²`` (its arc within a step,
    :func:`~qpformation.qp.sampled.motion_bounds`); a car's QP also keeps its cone of
    realisable commands, two rows ``n·u ≤ 0`` of kind ``REALISABLE``, where its
    optimum would leave it (:func:`~qpformation.qp.cones.with_cone`).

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

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInputError
from ..model.modes import Mode
from ..model.network import Network
from .status import CONSTRAINT_ROW, POSITIVITY_ROW, REALISABLE_ROW

__all__ = ["QPBatch", "QPProblem", "SampledRows", "relax", "relax_positivity", "relax_rates"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

_CRITICAL = int(Mode.CRITICAL)   # a plain int: comparing an array with an IntEnum is slow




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
        Constraint-edge column of each constraint row (-1 for the others; ``−2 − j``
        for a row of a close pair with robot row ``j``, :class:`~qpformation.Collisions`).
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

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.45]]))
    >>> problem = qf.qp.build(net, views, "R2", gain=1.0)
    >>> [qf.qp.RowKind(k).name for k in problem.kinds]
    ['CONSTRAINT']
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
    pos = kinds == POSITIVITY_ROW
    ax = np.where(pos, gx, 0.0).sum(axis=1)
    ay = np.where(pos, gy, 0.0).sum(axis=1)
    base = np.broadcast_to(np.eye(2), (k, 2, 2)) if P is None else P
    Pr = base + weight * np.stack([np.stack([ax * ax, ax * ay], -1),
                                   np.stack([ax * ay, ay * ay], -1)], -2)
    return Pr, np.where(pos, 0.0, gx), np.where(pos, 0.0, gy), np.where(pos, 1.0, h)


def relax_rates(h: FloatArray, kinds: NDArray[np.int8]) -> FloatArray:
    """Right-hand sides (k, g), every negative constraint rate raised to 0 (``u = 0`` feasible)."""
    return np.where(kinds == CONSTRAINT_ROW, np.maximum(h, 0.0), h)


def relax(problem: QPProblem, level: str) -> QPProblem:
    """The problem with its positivity row or its rates relaxed (as the solve does).

    Parameters
    ----------
    problem : QPProblem
    level : {"positivity", "rates"}
        ``"positivity"``: :func:`relax_positivity`, the row removed.
        ``"rates"``: :func:`relax_rates` (positivity kept hard).

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.45]]))
    >>> problem = qf.qp.build(net, views, "R2")
    >>> relaxed = qf.qp.relax(problem, "rates")
    >>> relaxed.robot, bool((relaxed.b >= 0).all())      # u = 0 is feasible now
    ('R2', True)
    """
    kinds = problem.kinds[None]
    if level == "positivity":
        pos = problem.kinds == POSITIVITY_ROW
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
    cones : tuple of four ndarrays (k,) or None
        ``(steers, heading, side, ratio)`` of the batch's robots: which are cars, their
        headings [rad], and the cone each keeps this step
        (:func:`~qpformation.qp.sampled.car_nominal`); None: no car in the network.
    nominal : ndarray (n, 2) or None
        Every robot's nominal motion [m/s]: eq. 3 saturated to its speed limit and, for
        a car, moved into its cone as the car itself would
        (:func:`~qpformation.qp.sampled.car_nominal`).
    """

    bound: FloatArray
    curvature: FloatArray
    dt: float
    grad_error: FloatArray | None = None
    cones: tuple[NDArray[np.bool_], FloatArray, FloatArray, FloatArray] | None = None
    nominal: FloatArray | None = None


def _cat_cones(parts: list[QPBatch]) -> Any:
    """The cars' cone data of several batches, concatenated."""
    cones = [p.sampled.cones for p in parts if p.sampled is not None]
    if len(cones) != len(parts) or any(c is None for c in cones):
        raise InvalidInputError("QPBatch.stack: every part needs the cars' cone data")
    return tuple(np.concatenate([c[i] for c in cones]) for i in range(4))  # type: ignore[index]


@dataclass(frozen=True)
class QPBatch:
    """The QPs of several robots, padded to a common number of rows ``g``.

    Constraint rows come first (then, for a car re-solved in its cone, its two cone
    rows), then padding (``0·u ≤ 1``, never active), and the last slot is the
    positivity row (or padding). Rows are kept by their components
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
        Constraint-edge column of constraint rows (-1 otherwise; ``−2 − j`` for a row
        of a close pair with robot row ``j``).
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
        Rows of each robot in the slots before the last (its constraint rows and a
        car's two cone rows, packed first); None: counted from ``kinds`` when asked
        (:meth:`constraint_counts`).

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.45]]))
    >>> batch = qf.qp.build_batch(net, views, gain=1.0)
    >>> isinstance(batch, qf.qp.QPBatch), batch.rows_of.tolist()
    (True, [0, 1, 2])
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

    def take(self, which: IntArray) -> QPBatch:
        """The batch of the robots ``which`` (batch indices) alone."""
        w = np.asarray(which, dtype=np.intp)

        def pick(a: Any) -> Any:          # a[w]: take is much faster on rows of pairs
            return None if a is None else a.take(w, axis=0)

        rows = self.sampled
        if rows is not None:
            rows = replace(rows, bound=pick(rows.bound), curvature=pick(rows.curvature),
                           grad_error=pick(rows.grad_error),
                           cones=None if rows.cones is None
                           else tuple(pick(c) for c in rows.cones),  # type: ignore[arg-type]
                           )
        return QPBatch(pick(self.rows_of), pick(self.u_nom), pick(self.gx), pick(self.gy),
                       pick(self.h), pick(self.kinds), pick(self.edges), pick(self.gval),
                       pick(self.source_side), pick(self.modes), pick(self.P), rows,
                       pick(self.counts))

    @staticmethod
    def stack(parts: list[QPBatch]) -> QPBatch:
        """Several batches as one, padded to the widest (the positivity slot last).

        The solvers and the scale-back treat every robot's QP on its own, so a
        robot may appear in several parts (the filter's two cone variants of a car).
        """
        width = max(p.h.shape[1] for p in parts)

        def cat(name: str, fill: Any, sampled: bool = False) -> NDArray[Any]:
            out = []
            for p in parts:
                a = getattr(p.sampled if sampled else p, name)
                k, w = a.shape
                b = np.full((k, width), fill, dtype=a.dtype)
                b[:, :w - 1], b[:, -1] = a[:, :w - 1], a[:, -1]
                out.append(b)
            return np.concatenate(out)

        first = parts[0].sampled
        sampled = None
        if first is not None:
            sampled = replace(first, bound=cat("bound", np.inf, True),
                              curvature=cat("curvature", 0.0, True),
                              grad_error=None if first.grad_error is None
                              else cat("grad_error", 0.0, True),
                              cones=None if first.cones is None else _cat_cones(parts))
        counts = (None if any(p.counts is None for p in parts)
                  else np.concatenate([p.counts for p in parts]))  # type: ignore[misc]
        return QPBatch(np.concatenate([p.rows_of for p in parts]),
                       np.concatenate([p.u_nom for p in parts]), cat("gx", 0.0), cat("gy", 0.0),
                       cat("h", 1.0), cat("kinds", -1), cat("edges", -1), cat("gval", 0.0),
                       None if parts[0].source_side is None else cat("source_side", False),
                       np.concatenate([p.modes for p in parts]), None, sampled, counts)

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
            return np.where(self.kinds[:, 0] == CONSTRAINT_ROW, z[:, 0], 0.0)
        gr = np.where(self.kinds == CONSTRAINT_ROW, self.gval, -np.inf)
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
            if kd == CONSTRAINT_ROW and e <= -2:         # a close pair's row (Collisions)
                named.append(f"collision with {network.robots[-2 - int(e)]!r}")
            elif kd == CONSTRAINT_ROW:
                lab = network.constraints[int(e)].label
                named.append(f"{lab} (source)" if s else lab)
            elif kd == POSITIVITY_ROW:
                named.append("positivity")
            elif kd == REALISABLE_ROW:
                named.append("steering cone")
            else:
                named.append("row")
        A = np.stack([self.gx[j][keep], self.gy[j][keep]], axis=-1)
        return QPProblem(network.robots[int(self.rows_of[j])], self.Pfull[j].copy(),
                         -self.u_nom[j], A, self.h[j][keep].copy(), kinds, edges,
                         tuple(named), int(self.modes[j]), self.u_nom[j].copy(),
                         slack_weight=slack_weight)


