"""Building each robot's QP safety filter apart from solving it (DESIGN §4).

Every robot ``i`` solves, from its local view only,

.. math::
    \\min_u \\tfrac12 \\|u - u_{nom}\\|^2 \\quad\\text{s.t.}\\quad
    \\nabla g_c\\cdot u \\le b_c \\;(c \\text{ active}),\\quad
    \\hat a_\\phi\\cdot u \\le 0 \\;(\\text{CRITICAL}),\\quad
    |u_x|, |u_y| \\le v_{max} \\;(\\text{box}),

written as ``min ½ uᵀPu + qᵀu  s.t.  A u ≤ b`` with ``P = I`` and ``q = −u_nom``.

- ``u_nom`` is the SAFE law, eq. 3 (``−k∇φ``, plus the leader's estimated velocity
  when ``feedforward`` is on).
- Constraint rows: ``ġ_c ≤ 0`` (DESIGN §4). ``b_c = 0`` with the neighbour held still
  (``neighbour_motion="static"``, the paper's reading); ``"estimate"`` subtracts the
  neighbour's own contribution, ``b_c = −∂g/∂q_source · v̂_source``; a violated
  constraint (``g_c ≥ 0``) adds the recovery rate, ``b_c −= κ g_c``.
- The positivity row is eq. 6's bound ``∇φ·u ≤ 0`` (so ``φ̇ ≤ 0``), normalised to a
  unit row ``â_φ = ∇φ/‖∇φ‖`` for conditioning. It is present only for CRITICAL robots:
  in UNSAFE the paper's eq. 4 ignores ``φ``, and a SAFE robot has nothing to filter.
- The box rows bound each axis by ``max_speed`` (optional).

A robot with no active constraint (SAFE) has only the box rows, whose optimum is the
clipped ``u_nom`` in closed form; the filter does not call a solver for it.

Relaxation (never silent, see :func:`relax`): first the positivity row becomes a
penalty ``(w/2)(â_φ·u)²`` (a slack of weight ``w`` that is exact when the hard rows
leave ``â_φ·u > 0`` everywhere), then the negative rates ``b_c < 0`` are relaxed to
``0``, the paper's static ``ġ_c ≤ 0``, which ``u = 0`` always satisfies.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import InvalidInputError, InvalidTypeError
from ..modes import Mode, classify
from ..potentials import gradients
from ..scenario import Network

__all__ = [
    "ROW_BOX",
    "ROW_CONSTRAINT",
    "ROW_POSITIVITY",
    "FilterOptions",
    "QPBatch",
    "QPProblem",
    "TeamTerms",
    "build",
    "build_batch",
    "relax",
    "team_terms",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: Row kind: ``ġ_c ≤ b_c`` of an active constraint edge.
ROW_CONSTRAINT = 0
#: Row kind: eq. 6's positivity bound ``â_φ·u ≤ 0``.
ROW_POSITIVITY = 1
#: Row kind: one side of the speed box ``±u_x, ±u_y ≤ v_max``.
ROW_BOX = 2
_KIND_NAMES = {ROW_CONSTRAINT: "constraint", ROW_POSITIVITY: "positivity", ROW_BOX: "box"}
_BOX_A = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
_BOX_NAMES = ("box:+x", "box:-x", "box:+y", "box:-y")
_EPS_GRAD = 1e-12
_CRITICAL = int(Mode.CRITICAL)   # a plain int: comparing an array with an IntEnum is slow


@dataclass(frozen=True)
class FilterOptions:
    """How each robot's QP is built (see the module docstring).

    Parameters
    ----------
    gain : float
        ``k`` [1/s] of the SAFE law (eq. 3).
    box : bool
        Add the box rows ``|u_x|, |u_y| ≤ max_speed``.
    neighbour_motion : {"static", "estimate"}
        ``"static"``: ``b_c = 0`` (neighbour held still, the paper's ``ġ ≤ 0``).
        ``"estimate"``: ``b_c = −∂g/∂q_source · v̂_source`` from ``views.source_velocity``.
    recovery_rate : float
        ``κ`` [1/s]: a violated constraint (``g ≥ 0``) gets ``b_c −= κ g_c``.
    feedforward : bool
        Add the leader's estimated velocity to ``u_nom`` (§III).
    slack_weight : float
        ``w`` [dimensionless] of the positivity slack when the QP is relaxed.
    """

    gain: float = 1.0
    box: bool = True
    neighbour_motion: str = "static"
    recovery_rate: float = 1.0
    feedforward: bool = False
    slack_weight: float = 1e4

    def __post_init__(self) -> None:
        v.real(self.gain, "gain", positive=True)
        v.real(self.recovery_rate, "recovery_rate", nonnegative=True)
        v.real(self.slack_weight, "slack_weight", positive=True)
        for name in ("box", "feedforward"):
            if not isinstance(getattr(self, name), bool):
                raise InvalidTypeError(f"{name} must be a bool, got {getattr(self, name)!r}")
        if self.neighbour_motion not in ("static", "estimate"):
            raise InvalidInputError("neighbour_motion must be 'static' or 'estimate', got "
                                    f"{self.neighbour_motion!r}")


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
        Linear term ``−u_nom`` [m/s].
    A : ndarray (r, 2)
        Row normals (constraint rows: ``∂g/∂q_robot`` [constraint units / m]).
    b : ndarray (r,)
        Right-hand sides [constraint units / s; m/s for box rows].
    kinds : ndarray of int (r,)
        :data:`ROW_CONSTRAINT`, :data:`ROW_POSITIVITY` or :data:`ROW_BOX` per row.
    edges : ndarray of int (r,)
        Constraint-edge column of each constraint row (-1 for the others).
    labels : tuple of str
        A name per row (``"R2->R1"``, ``"positivity"``, ``"box:+x"``...).
    mode : int
        The robot's :class:`~qpformation.Mode`.
    u_nom : ndarray (2,)
        The SAFE law (eq. 3) [m/s].
    relaxed : str
        ``"none"``, ``"positivity"`` or ``"rates"`` (see :func:`relax`).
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


def relax(problem: QPProblem, level: str) -> QPProblem:
    """The problem with its positivity row or its rates relaxed.

    Parameters
    ----------
    problem : QPProblem
    level : {"positivity", "rates"}
        ``"positivity"``: the positivity row is removed and its slack penalty
        ``(w/2)(â_φ·u)²`` enters the Hessian, ``P ← P + w â_φ â_φᵀ``. Where the hard
        rows force ``â_φ·u > 0`` (the only case it is used) this is the slack
        formulation ``min ½‖u−u_nom‖² + (w/2)s²``, ``â_φ·u ≤ s``.
        ``"rates"``: every constraint row's negative ``b_c`` becomes ``0``
        (the paper's static ``ġ ≤ 0``); ``u = 0`` is then feasible, positivity hard.
    """
    if level == "positivity":
        pos = problem.kinds == ROW_POSITIVITY
        if not pos.any():
            return replace(problem, relaxed="positivity")
        a = problem.A[pos][0]
        keep = ~pos
        return replace(problem, P=problem.P + problem.slack_weight * np.outer(a, a),
                       A=problem.A[keep], b=problem.b[keep], kinds=problem.kinds[keep],
                       edges=problem.edges[keep],
                       labels=tuple(lab for lab, k in zip(problem.labels, keep) if k),
                       relaxed="positivity")
    if level == "rates":
        b = np.where(problem.kinds == ROW_CONSTRAINT, np.maximum(problem.b, 0.0), problem.b)
        return replace(problem, b=b, relaxed="rates")
    raise InvalidInputError(f"relax: level must be 'positivity' or 'rates', got {level!r}")


@dataclass(frozen=True)
class TeamTerms:
    """The team's vectorised terms of one step (every robot, from its own view).

    Attributes
    ----------
    u_nom : ndarray (n, 2)
        SAFE law, eq. 3 [m/s].
    grad_phi : ndarray (n, 2)
        ``∇φ`` [m].
    g : ndarray (m,)
        Constraint values as the targets see them.
    grad_target : ndarray (m, 2)
        ``∂g/∂q_target`` of each edge.
    rate : ndarray (m,)
        ``b_c`` of each edge (meaningful where active).
    modes : ndarray of int8 (n,)
    active : ndarray of bool (m,)
    """

    u_nom: FloatArray
    grad_phi: FloatArray
    g: FloatArray
    grad_target: FloatArray
    rate: FloatArray
    modes: NDArray[np.int8]
    active: NDArray[np.bool_]


def team_terms(network: Network, views: Any, opts: FilterOptions) -> TeamTerms:
    """Eq. 3 and the constraint rows for every robot at once (from ``views`` only)."""
    net, k = network, opts.gain
    own = views.own
    grad_phi = gradients(own, views.leader, net.offset, net.goal, net.is_lead)
    g, grad_s, grad_t = net.evaluate(views.source, own[net.target])
    modes, active = classify(g, net.delta, net.target, net.n)
    u_nom = -k * grad_phi                                                   # eq. 3
    if opts.feedforward and views.leader_velocity is not None:
        u_nom = u_nom + np.where(net.is_lead[:, None], 0.0, views.leader_velocity)
    rate = np.zeros(net.m)
    if opts.neighbour_motion == "estimate" and views.source_velocity is not None:
        # ġ = ∂g/∂q_t·u + ∂g/∂q_s·v̂_s ≤ 0  ⇔  ∂g/∂q_t·u ≤ −∂g/∂q_s·v̂_s
        rate = -np.einsum("ij,ij->i", grad_s, views.source_velocity)
    if opts.recovery_rate > 0:
        rate = rate - opts.recovery_rate * np.maximum(g, 0.0)               # ġ ≤ −κ g
    return TeamTerms(u_nom, grad_phi, g, grad_t, rate, modes, active)


@dataclass(frozen=True)
class QPBatch:
    """The QPs of several robots, padded to a common number of rows.

    The general rows (constraint rows first, then the positivity slot) are padded to
    ``g`` slots with ``0·u ≤ 1`` (never active); the box, the same for every robot, is
    kept as its half-width ``vmax`` and appended as four rows by :attr:`full`.

    Attributes
    ----------
    rows_of : ndarray of int (k,)
        Network row of each robot in the batch.
    q : ndarray (k, 2)
        ``−u_nom`` [m/s].
    A : ndarray (k, g, 2)
        General rows.
    b : ndarray (k, g)
    kinds : ndarray of int8 (k, g)
        Row kinds (-1 for padding).
    edges : ndarray of int (k, g)
        Constraint-edge column of constraint rows (-1 otherwise).
    modes : ndarray of int8 (k,)
    u_nom : ndarray (k, 2)
        The SAFE law (eq. 3) [m/s].
    vmax : float
        Box half-width [m/s] (``inf``: no box rows).
    """

    rows_of: IntArray
    q: FloatArray
    A: FloatArray
    b: FloatArray
    kinds: NDArray[np.int8]
    edges: IntArray
    modes: NDArray[np.int8]
    u_nom: FloatArray
    vmax: float = np.inf

    @property
    def size(self) -> int:
        """Number of robots ``k`` in the batch."""
        return int(len(self.rows_of))

    @property
    def P(self) -> FloatArray:
        """Hessians (k, 2, 2): the identity."""
        return np.broadcast_to(np.eye(2), (self.size, 2, 2))

    @cached_property
    def full(self) -> tuple[FloatArray, FloatArray, NDArray[np.int8], IntArray]:
        """``(A, b, kinds, edges)`` with the four box rows appended (if any)."""
        if not np.isfinite(self.vmax):
            return self.A, self.b, self.kinds, self.edges
        k = self.size
        A = np.concatenate([self.A, np.broadcast_to(_BOX_A, (k, 4, 2))], axis=1)
        b = np.concatenate([self.b, np.full((k, 4), self.vmax)], axis=1)
        kinds = np.concatenate([self.kinds, np.full((k, 4), ROW_BOX, dtype=np.int8)], axis=1)
        edges = np.concatenate([self.edges, np.full((k, 4), -1, dtype=np.intp)], axis=1)
        return A, b, kinds, edges

    def problem(self, j: int, network: Network, slack_weight: float = 1e4) -> QPProblem:
        """Robot ``j`` of the batch as a :class:`QPProblem` (padding dropped)."""
        A, b, kinds_all, edges_all = self.full
        keep = kinds_all[j] >= 0
        edges = edges_all[j][keep]
        kinds = kinds_all[j][keep]
        named = []
        box_k = 0
        for e, kd in zip(edges, kinds):
            if kd == ROW_CONSTRAINT:
                named.append(network.constraints[int(e)].label)
            elif kd == ROW_POSITIVITY:
                named.append("positivity")
            else:
                named.append(_BOX_NAMES[box_k])
                box_k += 1
        return QPProblem(network.robots[int(self.rows_of[j])], np.eye(2),
                         self.q[j].copy(), A[j][keep].copy(), b[j][keep].copy(),
                         kinds, edges, tuple(named), int(self.modes[j]),
                         self.u_nom[j].copy(), slack_weight=slack_weight)


def assemble(network: Network, terms: TeamTerms, opts: FilterOptions,
             robots: IntArray, by_target: IntArray | None = None,
             every_active: bool = False) -> QPBatch:
    """Pad the rows of ``robots`` (network rows) into a :class:`QPBatch`.

    Parameters
    ----------
    network : Network
    terms : TeamTerms
    opts : FilterOptions
    robots : ndarray of int (k,)
        Network rows of the robots to build, in increasing order.
    by_target : ndarray of int (m,), optional
        The edges sorted by target (stable), to skip a sort per step.
    every_active : bool
        ``robots`` holds every robot with an active constraint (the filter's case),
        so no active edge needs filtering out.
    """
    net = network
    k = len(robots)
    slot_of = np.full(net.n, -1, dtype=np.intp)
    slot_of[robots] = np.arange(k)
    if by_target is None:
        by_target = np.argsort(net.target, kind="stable")
    act = by_target[terms.active[by_target]]              # active edges, by target
    tj = slot_of[net.target[act]]
    if not every_active:
        keep = tj >= 0
        act, tj = act[keep], tj[keep]
    counts = np.bincount(tj, minlength=k)
    cmax = int(counts.max()) if len(act) else 0
    rank = np.arange(len(act)) - (np.cumsum(counts) - counts)[tj]
    g = cmax + 1
    A = np.zeros((k, g, 2))
    b = np.ones((k, g))
    kinds = np.full((k, g), -1, dtype=np.int8)
    edges = np.full((k, g), -1, dtype=np.intp)
    A[tj, rank] = terms.grad_target[act]
    b[tj, rank] = terms.rate[act]
    kinds[tj, rank] = ROW_CONSTRAINT
    edges[tj, rank] = act
    modes = terms.modes[robots]
    gp = terms.grad_phi[robots]
    norm = np.sqrt(np.einsum("ij,ij->i", gp, gp))
    pos = (modes == _CRITICAL) & (norm > _EPS_GRAD)
    A[:, cmax] = gp * (pos / np.where(pos, norm, 1.0))[:, None]             # eq. 6
    b[:, cmax] = ~pos
    kinds[:, cmax] = 2 * pos.view(np.int8) - 1                              # 1 or -1
    u_nom = terms.u_nom[robots]
    return QPBatch(np.asarray(robots, dtype=np.intp), -u_nom, A, b, kinds, edges, modes,
                   u_nom, net.max_speed if opts.box else np.inf)


def _options(kw: dict[str, Any]) -> FilterOptions:
    try:
        return FilterOptions(**kw)
    except TypeError as exc:
        raise InvalidInputError(f"qp.build: {exc}") from None


def build_batch(network: Network, views: Any, **options: Any) -> QPBatch:
    """Every robot's QP of one step, padded into a :class:`QPBatch`.

    Parameters
    ----------
    network : Network
    views : Views
        The robots' local views.
    **options
        Fields of :class:`FilterOptions`.
    """
    opts = _options(options)
    terms = team_terms(network, views, opts)
    return assemble(network, terms, opts, np.arange(network.n))


def build(network: Network, views: Any, robot: str | int, **options: Any) -> QPProblem:
    """One robot's QP of one step (DESIGN §4), built from its local view.

    Parameters
    ----------
    network : Network
    views : Views
        The robots' local views (only ``robot``'s rows enter its problem).
    robot : str or int
        The robot, by name or row.
    **options
        Fields of :class:`FilterOptions` (``gain``, ``box``, ``neighbour_motion``,
        ``recovery_rate``, ``feedforward``, ``slack_weight``).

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
    terms = team_terms(network, views, opts)
    batch = assemble(network, terms, opts, np.array([i], dtype=np.intp))
    prob = batch.problem(0, network, opts.slack_weight)
    return replace(prob, build_time=time.perf_counter() - t0)


def kind_name(kind: int) -> str:
    """Human name of a row kind."""
    return _KIND_NAMES.get(int(kind), "padding")
