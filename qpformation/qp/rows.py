"""The rows of one step: each robot's QP built from its own view (paper §V, eq. 6)."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import limits
from ..errors import InvalidInputError, InvalidTypeError
from ..laws import TeamTerms, team_terms
from ..model.collisions import close_pairs
from ..model.modes import Mode
from ..model.network import Network
from ..model.robots import saturate
from .options import FilterOptions
from .pairs import PairRows, pair_rows
from .problem import QPBatch, QPProblem, SampledRows
from .sampled import (
    MotionBounds,
    car_nominal,
    cone_reach,
    motion_bounds,
    rounding_margin,
    sampled_bound,
)
from .status import CONSTRAINT_ROW, EPS_GRAD, POSITIVITY_ROW, RowKind

_CRITICAL = int(Mode.CRITICAL)   # a plain int: comparing an array with an IntEnum is slow
__all__ = ["RowPlan", "assemble", "build", "build_batch", "check_sampled_scope",
           "row_plan"]


FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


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
    motion : MotionBounds or None
        The robots' :func:`~qpformation.qp.sampled.motion_bounds` for the period
        (``"sampled"``).
    speed : ndarray (c,) or None
        Each candidate's keeper's speed limit [m/s]; None: one for all
        (``Network.max_speed``).
    arc : ndarray (c,) or None
        Each candidate's keeper's ``ρ`` [dimensionless]; None where every ``ρ`` is 0
        (point robots). ``curvature`` is then ``L(1 + ρ)²``.
    reach : float
        The largest ``v(1 + ρ)`` [m/s]: how fast any reference point moves.
    collision_radius : float
        The neighbour search's radius [m] for the network's
        :class:`~qpformation.Collisions` (:meth:`~qpformation.Collisions.search_radius`),
        0 without (``"sampled"``).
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
    motion: MotionBounds | None = None
    speed: FloatArray | None = None
    arc: FloatArray | None = None
    reach: float = 0.0
    collision_radius: float = 0.0


def row_plan(network: Network, opts: FilterOptions, dt: float | None = None) -> RowPlan:
    """The :class:`RowPlan` of a network under ``opts`` (cached by the filter per network).

    ``dt`` [s], the control period, is needed by ``"sampled"`` (the robots' motion
    bounds depend on it).
    """
    if opts.safety == "paper":
        keeper = network.target
        return RowPlan(keeper, np.argsort(keeper, kind="stable"))
    if dt is None:
        raise InvalidInputError("the sampled rows need the control period dt [s]")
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
    motion = motion_bounds(network, float(dt))
    curvature = np.tile(network.curvature, 2)
    speed = arc = None
    if np.any(motion.speed != network.max_speed):
        speed = motion.speed[keeper]
    if motion.arc.any():
        arc = motion.arc[keeper]
        curvature = curvature * (1.0 + arc) ** 2                 # L' = L(1 + ρ)²
    reach = float(np.max(motion.speed * (1.0 + motion.arc), initial=network.max_speed))
    radius = 0.0
    if network.collisions is not None:
        radius = network.collisions.search_radius(float(dt), reach, opts.margin)
    return RowPlan(keeper, np.argsort(keeper, kind="stable"), curvature, margin_g, live,
                   slope, offset, lam, give, motion, speed, arc, reach, radius)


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
             plan: RowPlan | None = None,
             pairs: tuple[IntArray, IntArray] | None = None) -> QPBatch:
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
    pairs : (ndarray of int, ndarray of int), optional
        The close pairs of the network's :class:`~qpformation.Collisions` this step
        (``"sampled"``; default: :func:`~qpformation.model.collisions.close_pairs` of
        ``views.own`` within ``plan.collision_radius``). Their rows follow the edges'
        (:func:`pair_rows`); a row of a pair has edge ``−2 − other`` in the batch.

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.laws import team_terms
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.45]]))
    >>> batch = qf.qp.assemble(net, team_terms(net, views, gain=1.0), qf.qp.FilterOptions(),
    ...                        views=views)
    >>> isinstance(batch, qf.qp.QPBatch)
    True
    """
    net = network
    m = net.m
    near: PairRows | None = None
    if plan is None:
        plan = row_plan(net, opts, dt)
    order, keeper = plan.order, plan.keeper
    sampled = None
    cone: tuple[FloatArray, FloatArray, FloatArray] | None = None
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
        g_s, grad_ss, grad_st = net.evaluate(own.take(net.source, axis=0), views.target)
        gval = np.concatenate([terms.g, g_s])
        nx = np.concatenate([terms.grad_target[:, 0], grad_ss[:, 0]])
        ny = np.concatenate([terms.grad_target[:, 1], grad_ss[:, 1]])
        if plan.margin_g is not None:
            extra = plan.margin_g                                          # range: r − ε
            if plan.margin_slope is not None and plan.margin_offset is not None:
                ehat = np.sqrt(np.maximum(plan.margin_offset - gval, 0.0))  # ‖ê‖ = √(d² − ĝ)
                extra = extra + plan.margin_slope * ehat                   # collision: 2ε‖ê‖
            gval = gval + extra
        if plan.motion is None or plan.curvature is None:
            raise InvalidInputError("assemble: a sampled RowPlan needs the period: "
                                    "row_plan(network, opts, dt)")
        mb, curv = plan.motion, plan.curvature
        vk: float | FloatArray = net.max_speed if plan.speed is None else plan.speed
        lam = plan.grad_error
        arc, give_g, live = plan.arc, plan.give_g, plan.live
        other = np.concatenate([terms.grad_source, grad_st])       # the other robot's ∇ĝ
        if net.collisions is not None:
            if pairs is None:
                pairs = close_pairs(own, plan.collision_radius)
            near = pair_rows(net, own, pairs, opts.margin)
            c2, p2 = 2 * m, len(near.keeper)
            keeper = np.concatenate([keeper, near.keeper])
            order = np.argsort(keeper, kind="stable")
            gval = np.concatenate([gval, near.g])
            nx = np.concatenate([nx, near.grad[:, 0]])
            ny = np.concatenate([ny, near.grad[:, 1]])
            other = np.concatenate([other, near.grad_other])
            curv = np.concatenate([curv, np.zeros(p2)])             # concave: L = 0
            if plan.speed is not None:
                vk = np.concatenate([plan.speed, mb.speed[near.keeper]])
            if lam is not None or near.lam is not None:
                lam = np.concatenate([np.zeros(c2) if lam is None else lam,
                                      np.zeros(p2) if near.lam is None else near.lam])
            if arc is not None:
                arc = np.concatenate([arc, mb.arc[near.keeper]])
            if give_g is not None:
                give_g = np.concatenate([give_g, np.zeros(p2)])
            if live is not None:
                live = np.concatenate([live, np.ones(p2, dtype=bool)])
        norm = np.sqrt(nx * nx + ny * ny)
        if arc is not None:        # ‖∇g·e‖ ≤ (‖∇ĝ‖ + λ)·ρ·‖w‖ on the arc's deviation
            lam = (norm if lam is None else norm + lam) * arc + (0.0 if lam is None
                                                                else lam)
        u0 = saturate(terms.u_nom, net.max_speed if plan.speed is None else mb.speed)[0]
        if mb.steers.any():
            heading = views.heading
            if heading is None:
                raise InvalidInputError(
                    "the sampled rows of a car need each robot's own heading "
                    "(Views.heading): its steering cone turns with it")
            if mb.steers.all():
                u0, cone_side, ratio = car_nominal(u0, heading, mb.forward, mb.reverse)
            else:
                cars = np.flatnonzero(mb.steers)
                cone_side, ratio = np.ones(net.n), np.full(net.n, np.inf)
                u0[cars], cone_side[cars], ratio[cars] = car_nominal(
                    u0[cars], heading[cars], mb.forward[cars], mb.reverse[cars])
            cone = (heading, cone_side, ratio)
        largest = max(float(np.abs(own).max(initial=0.0)),
                      float(np.abs(views.source).max(initial=0.0)),
                      float(np.abs(views.target).max(initial=0.0)))

        def coords() -> FloatArray:                # each row's largest coordinate [m]
            ps = np.abs(own.take(net.source, axis=0)).max(axis=1)
            pt = np.abs(own.take(net.target, axis=0)).max(axis=1)
            ss, st = np.abs(views.source).max(axis=1), np.abs(views.target).max(axis=1)
            rows = [np.maximum(pt, ss), np.maximum(ps, st)]
            if near is not None:
                rows.append(np.maximum(np.abs(own[near.keeper]).max(axis=1, initial=0.0),
                                       np.abs(own[near.other]).max(axis=1, initial=0.0)))
            return np.concatenate(rows)

        eps = rounding_margin(norm + np.sqrt(np.einsum("ij,ij->i", other, other)), curv,
                              float(dt), plan.reach, largest, coords)
        along = norm
        if cone is not None and give_g is not None:
            # a car closes in only within its cone: the decrease it can make is ‖∇ĝ‖
            # times its reach along −∇ĝ
            on = np.flatnonzero(mb.steers[keeper] & (norm > EPS_GRAD))
            kc = keeper[on]
            direction = -np.stack([nx[on], ny[on]], axis=1) / norm[on][:, None]
            along = norm.copy()
            along[on] = norm[on] * cone_reach(direction, cone[0][kc], cone[1][kc],
                                              cone[2][kc])
        bound = sampled_bound(gval, opts.gamma, eps, give_g, along, lam, curv,
                              float(dt), vk)
        rate = (bound - gval) / (2.0 * dt) - curv * dt * vk * vk
        if lam is not None:
            rate = rate - lam * vk                           # ∇ĝ·u + λ‖u‖ ≤ ∇ĝ·u + λv
        include = rate < norm * vk                                  # can bind within v
        if live is not None:
            include &= live                           # a one-robot constraint: one row
        every = robots is None
        if robots is None:
            hit = np.zeros(net.n, dtype=bool)
            hit[keeper[include]] = True
            robots = np.flatnonzero(hit)
        sampled = (bound, curv, lam)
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
    kinds[slot, rank] = CONSTRAINT_ROW
    side = None
    if near is None:
        edges[slot, rank] = chosen % m if m else chosen
    else:                                      # a pair's row: edge −2 − the other robot
        edge_of = np.concatenate([np.arange(m), np.arange(m), -2 - near.other])
        edges[slot, rank] = edge_of[chosen]
    if opts.safety == "sampled":
        side = np.zeros((k, width), dtype=bool)
        side[slot, rank] = (chosen >= m) & (chosen < 2 * m)
    robots = np.asarray(robots, dtype=np.intp)
    modes = terms.modes[robots]
    gp = terms.grad_phi.take(robots, axis=0)
    norm = np.sqrt(np.einsum("ij,ij->i", gp, gp))
    pos = (modes == _CRITICAL) & (norm > EPS_GRAD) & (counts > 0)
    scale = pos / np.where(pos, norm, 1.0)
    last = width - 1
    gx[:, last] = gp[:, 0] * scale                            # eq. 6: â_φ·u ≤ 0
    gy[:, last] = gp[:, 1] * scale
    h[:, last] = ~pos
    kinds[pos, last] = POSITIVITY_ROW                 # the last slot is padding otherwise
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
        cones = None
        if cone is not None:
            rb = robots
            cones = (plan.motion.steers[rb], cone[0][rb], cone[1][rb],  # type: ignore[union-attr]
                     cone[2][rb])
        rows_sampled = SampledRows(bnd, cv, float(dt), lam, cones,   # type: ignore[arg-type]
                                   u0)
    return QPBatch(robots, u0.take(robots, axis=0), gx, gy, h, kinds, edges,
                   gfull, side, modes, None, rows_sampled, counts)




def check_sampled_scope(network: Network, who: str, dt: float | None = None,
                        holonomic: bool = False) -> None:
    """Refuse what the sampled-time guarantee does not cover, naming the culprit.

    ``who`` names the controller in the message (``"QPSafetyFilter"``...). The
    guarantee is for robots whose model gives its
    :class:`~qpformation.model.robots.Kinematics` (point robots, unicycles and cars;
    with ``holonomic``, point robots only) and constraints with a curvature bound
    (``docs/design.md``, *The sampled-time filter* and *Robots that turn*). A car
    whose own loop lets its heading overshoot within a sub-step (``v·h > 2l``, ``h``
    the sub-step within ``dt``) keeps no forward cone of commands and is refused.
    """
    for i, kin in enumerate(network.kinematics):
        name, model = network.robots[i], network.models[i]
        if kin is None:
            raise InvalidInputError(
                f"{who}(safety='sampled'): the model of robot {name!r} ({model}) does not say "
                "how its reference point moves within a step (a Kinematics attribute "
                "'kinematics', as SingleIntegrator, Unicycle and CarLike have), so the "
                "sampled rows cannot bound its next position")
        if holonomic and not kin.holonomic:
            raise InvalidInputError(
                f"{who}(safety='sampled') guarantees g <= 0 for point robots only, not "
                f"robot {name!r} ({model}): the team QP's joint rows do not bound a "
                "turning robot's arc or a car's steering cone; "
                "QPSafetyFilter(safety='sampled') covers unicycles and cars")
        if dt is not None and kin.steers:
            h = dt / limits.substeps(dt, kin.substep)
            if kin.max_speed * h > 2.0 * kin.reference_distance:
                raise InvalidInputError(
                    f"{who}(safety='sampled'): robot {name!r} ({model}) moves "
                    f"max_speed × sub-step = {kin.max_speed:g} m/s × {h:g} s = "
                    f"{kin.max_speed * h:.4g} m per sub-step, more than twice its "
                    f"reference_distance ({kin.reference_distance:g} m): its heading "
                    "overshoots within a sub-step, so no forward cone of commands stays "
                    "realisable through a step; use a shorter substep")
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

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.45]]))
    >>> batch = qf.qp.build_batch(net, views, gain=1.0)
    >>> batch.u_nom.shape
    (3, 2)
    """
    opts = _options(options)
    terms = team_terms(network, views, opts.gain, opts.feedforward)
    return assemble(network, terms, opts, views, dt, np.arange(network.n))


def build(network: Network, views: Any, robot: str | int, dt: float | None = None,
          **options: Any) -> QPProblem:
    """One robot's QP of one step, built from its local view (``docs/design.md``).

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

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.45]]))
    >>> problem = qf.qp.build(net, views, "R2", gain=1.0)
    >>> problem.robot, problem.A.shape[1]
    ('R2', 2)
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
