"""The sampled-time condition's bound T_c, its rounding margin and its exact scale-back."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .. import limits
from ..errors import InvalidInputError
from ..model.cars import cone_projection
from ..model.network import Network
from ..model.robots import Kinematics
from .problem import QPBatch
from .status import CONSTRAINT_ROW  # noqa: E402

__all__ = [
    "GIVE_RECOVERY", "ROUNDOFF", "MotionBounds", "car_nominal", "cone_reach", "cone_rows",
    "motion_bounds", "needs_scale", "onto_cone", "rounding_margin",
    "sampled_bound", "sampled_scale", "stable_roots",
]


FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class MotionBounds:
    """How far each robot's step can stray from the straight one (n,) each.

    A robot commanded ``u`` (saturated to ``w``, ``‖w‖ ≤ v``) moves its reference point
    over one period ``dt`` by ``τw + e`` with ``τ ∈ [0, dt]`` (faults, turn-rate
    limits) and ``‖e‖ ≤ τ‖w‖ρ`` (``docs/design.md``, *Robots that turn*).

    Attributes
    ----------
    speed : ndarray (n,)
        ``v`` [m/s], the speed limit.
    arc : ndarray (n,)
        ``ρ`` [dimensionless]: ``min(v/l, ω_max, v sin β/l)·h/2``, ``h`` the robot's
        own loop period within ``dt`` (``dt / ⌈dt/substep⌉``); 0 for a point robot.
    forward, reverse : ndarray (n,)
        ``tan`` of the half-angles of the cones of commands a car realises through a
        whole step, forward and in reverse (``inf``: any direction, a robot that does
        not steer; a negative ``reverse``: no reverse cone).
    steers : ndarray of bool (n,)
        Which robots realise only the commands inside their cones.
    """

    speed: FloatArray
    arc: FloatArray
    forward: FloatArray
    reverse: FloatArray
    steers: NDArray[np.bool_]


def motion_bounds(network: Network, dt: float) -> MotionBounds:
    """The :class:`MotionBounds` of a network's robots for the control period ``dt`` [s].

    A robot whose reference point is ``l`` ahead of its axle and whose own loop holds
    ``(v, ω)`` for ``h`` seconds moves that point at ``R(ωt)w`` within each hold (the
    commanded velocity turning with the heading), so each hold is ``h·w`` off by at
    most ``|ω|‖w‖h²/2`` with ``|ω| ≤ min(‖w‖/l, ω_max)`` (``‖w‖ sin β/l`` inside a
    car's cone of half-angle ``β = atan c``): over the step, ``‖e‖ ≤ τ‖w‖ρ``. A car
    commanded inside its forward cone turns towards the command, which stays inside
    while ``v·h ≤ 2l``; in reverse it turns away, by at most ``Δ = v·dt·sin β/l`` over
    the step, so the reverse cone it realises throughout has half-angle ``β − Δ``.

    Raises
    ------
    InvalidInputError
        A robot whose model gives no :class:`~qpformation.model.robots.Kinematics`.
    """
    n = network.n
    speed = np.asarray(network.max_speeds, dtype=float)
    arc = np.zeros(n)
    forward = np.full(n, np.inf)
    reverse = np.full(n, np.inf)
    steers = np.zeros(n, dtype=bool)
    cache: dict[int, tuple[float, float, float, bool]] = {}
    for i, kin in enumerate(network.kinematics):
        if kin is None:
            raise InvalidInputError(
                f"the model of robot {network.robots[i]!r} ({network.models[i]}) does not "
                "say how its reference point moves within a step (a Kinematics attribute "
                "'kinematics'), so the sampled rows cannot bound its next position")
        key = id(kin)
        got = cache.get(key)
        if got is None:
            got = cache[key] = _bounds_of(kin, dt)
        arc[i], forward[i], reverse[i], steers[i] = got
    return MotionBounds(speed, arc, forward, reverse, steers)


def _bounds_of(kin: Kinematics, dt: float) -> tuple[float, float, float, bool]:
    """``(ρ, tan β_f, tan β_r, steers)`` of one robot's kinematics (:func:`motion_bounds`)."""
    v, ell = float(kin.max_speed), float(kin.reference_distance)
    sub, turn, c = float(kin.substep), float(kin.max_turn_rate), float(kin.cone)
    if sub == 0.0 or math.isinf(ell):
        return 0.0, math.inf, math.inf, False
    h = dt / limits.substeps(dt, sub)
    rate = min(v / ell, turn)
    if math.isinf(c):
        return 0.5 * rate * h, math.inf, math.inf, False
    sin_beta = c / math.hypot(1.0, c)
    rate = min(rate, v * sin_beta / ell)
    back = math.atan(c) - v * dt * sin_beta / ell
    return 0.5 * rate * h, c, (math.tan(back) if back > 0 else -1.0), True


def _body(u: FloatArray, heading: FloatArray) -> tuple[FloatArray, FloatArray,
                                                     FloatArray, FloatArray]:
    """``(a, b, cos θ, sin θ)``: forward and lateral components of ``u`` (k, 2) [m/s]."""
    c, s = np.cos(heading), np.sin(heading)
    return u[:, 0] * c + u[:, 1] * s, u[:, 1] * c - u[:, 0] * s, c, s


def _world(a: FloatArray, b: FloatArray, c: FloatArray, s: FloatArray) -> FloatArray:
    return np.stack([a * c - b * s, a * s + b * c], axis=1)


def car_nominal(u0: FloatArray, heading: FloatArray, forward: FloatArray, reverse: FloatArray
                ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Cars' nominal motion and the cone each keeps this step: ``(motion, side, ratio)``.

    ``motion`` (k, 2) [m/s] is the nearest point of ``u0`` (k, 2) in the double cone
    (the car model's own projection,
    :func:`~qpformation.model.cars.cone_projection`): what the car itself would do
    with it. The cone is the forward one (``side = 1``, ratio ``tan β``) where
    ``u0`` points ahead or the car has no reverse cone, else the reverse one
    (``side = −1``, ratio ``tan(β − Δ)``, :func:`motion_bounds`). Both contain ``u = 0``.
    """
    a, b, c, s = _body(u0, heading)
    back = (a < 0) & (reverse >= 0)
    pa, pb = cone_projection(a, b, forward, forward)
    return _world(pa, pb, c, s), np.where(back, -1.0, 1.0), np.where(back, reverse, forward)


def cone_rows(heading: FloatArray, side: FloatArray, ratio: FloatArray
              ) -> tuple[FloatArray, FloatArray]:
    """The cone ``|u·e2| ≤ ratio·side·(u·e1)`` as two unit rows ``n·u ≤ 0``: (k, 2) each."""
    c, s = np.cos(heading), np.sin(heading)
    scale = 1.0 / np.sqrt(1.0 + ratio * ratio)
    e1 = np.stack([c, s], axis=1)
    e2 = np.stack([-s, c], axis=1)
    t = (ratio * side * scale)[:, None]
    return e2 * scale[:, None] - t * e1, -e2 * scale[:, None] - t * e1


def onto_cone(x: FloatArray, heading: FloatArray, side: FloatArray, ratio: FloatArray
              ) -> FloatArray:
    """``x`` (k, 2) [m/s] moved to its nearest point of each car's chosen cone.

    The solvers keep the cone rows to their tolerance; this makes the command one the
    car realises exactly (a no-op for a command already inside).
    """
    a, b, c, s = _body(x, heading)
    pa, pb = cone_projection(side * a, b, ratio, -1.0)
    return _world(side * pa, pb, c, s)


def cone_reach(direction: FloatArray, heading: FloatArray, side: FloatArray,
               ratio: FloatArray) -> FloatArray:
    """How much of a unit ``direction`` (k, 2) a car can move along inside its cone (k,).

    ``max d·direction`` over unit ``d`` in the cone, which for a convex cone is the
    length of the direction's projection onto it: 1 inside it, the cosine to its
    nearest edge outside, 0 beyond 90° from both edges.
    """
    a, b, _, _ = _body(direction, heading)
    pa, pb = cone_projection(side * a, b, ratio, -1.0)
    return np.asarray(np.hypot(pa, pb))        # max over the cone's unit d = ‖P(direction)‖


#: ``ε_num`` [constraint units]: the sampled bound keeps ``g ≤ −ε_num`` after a step, so
#: floating-point rounding cannot carry ``g`` above 0.
NUMERIC_MARGIN = 1e-10


#: The unit roundoff of float64 [dimensionless].
ROUNDOFF = 2.0 ** -53


def rounding_margin(grad: FloatArray, curvature: FloatArray, dt: float, vmax: float,
                    largest: float, coords: Callable[[], FloatArray]) -> float | FloatArray:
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
    holds at any offset. One number for every row where none needs more than
    :data:`NUMERIC_MARGIN` (checked with ``largest``, a bound on every ``M``), else one
    per row (``coords()``, each row's ``M``, is then called). The per-robot filter's rows
    and the team QP's joint rows take it alike.

    Parameters
    ----------
    grad : ndarray (r,)
        ``‖∇_i ĝ‖ + ‖∇_j ĝ‖`` of each row, both robots' gradients [constraint units / m].
    curvature : ndarray (r,)
        ``L`` of each row's constraint [dimensionless].
    dt, vmax : float
        Control period [s] and speed limit [m/s].
    largest : float
        A bound on the coordinate magnitude of every row's robots [m].
    coords : callable
        ``() -> (r,)``: each row's ``M`` [m].

    Examples
    --------
    >>> import numpy as np
    >>> from qpformation.qp import rounding_margin
    >>> eps = rounding_margin(np.ones((1, 2)), np.array([2.0]), dt=0.05, vmax=0.2, largest=10.0,
    ...                       coords=lambda: np.zeros((1, 2)))
    >>> bool(np.all(eps >= 1e-10))
    True
    """
    if not len(grad):
        return NUMERIC_MARGIN
    reach = 2.0 * dt * vmax
    total = grad + 4.0 * dt * vmax * (curvature + 2.0)
    if 8.0 * ROUNDOFF * (largest + reach) * float(total.max()) <= NUMERIC_MARGIN:
        return NUMERIC_MARGIN
    return np.maximum(NUMERIC_MARGIN, 8.0 * ROUNDOFF * (coords() + reach) * total)


#: ``θ``: the share of its largest one-step decrease a keeper in recovery of its give
#: is asked for (:func:`sampled_bound`).
GIVE_RECOVERY = 0.5


def sampled_bound(gval: FloatArray, gamma: float, eps: float | FloatArray,
                  give: FloatArray | None = None, grad: FloatArray | None = None,
                  grad_error: FloatArray | None = None, curvature: FloatArray | None = None,
                  dt: float = 0.0, vmax: float | FloatArray = 0.0) -> FloatArray:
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
    without give (``docs/design.md``, *The sampled-time filter*).

    Examples
    --------
    >>> import numpy as np
    >>> from qpformation.qp import sampled_bound
    >>> sampled_bound(np.array([-0.8, -0.1]), gamma=0.5, eps=0.0).round(3).tolist()
    [-0.4, -0.05]
    """
    bound = np.minimum(0.0, (1.0 - gamma) * gval) - eps
    if give is None or grad is None or curvature is None:
        return np.asarray(bound)
    lam = 0.0 if grad_error is None else grad_error
    decrease = 2.0 * dt * vmax * (grad - lam) - 2.0 * curvature * dt * dt * vmax * vmax
    plain = give + np.minimum(0.0, (1.0 - gamma) * (gval - give)) - eps
    recovery = np.minimum(gval - GIVE_RECOVERY * np.maximum(decrease, 0.0), plain)
    return np.asarray(np.where(give > 0, np.maximum(bound, recovery), bound))


def stable_roots(qa: FloatArray, qb: FloatArray, qc: FloatArray
                 ) -> tuple[NDArray[np.bool_], FloatArray, FloatArray]:
    """The roots of ``qa·s² + qb·s + qc = 0`` in forms that do not cancel: ``(real, r1, r2)``.

    ``s± = (−b ± √Δ)/(2a) = 2c/(−b ∓ √Δ)``: with ``big = −b ∓ √Δ``, the larger in size,
    ``r1 = big/(2a)`` and ``r2 = 2c/big`` (``real``: ``Δ ≥ 0``; a negative ``Δ`` is taken
    as 0). Where ``a = 0``, ``r1`` is the linear root ``−c/b`` (``inf`` for ``b = 0``);
    ``big = 0`` is a double root at 0. The sampled scale-backs of the per-robot rows
    (:func:`sampled_scale`) and of the team's joint rows
    (:func:`~qpformation.qp.team.central_scale`) both solve their bound with it.
    """
    disc = qb * qb - 4.0 * qa * qc
    real = disc >= 0.0
    root = np.sqrt(np.where(real, disc, 0.0))
    big = np.where(qb > 0, -qb - root, -qb + root)          # −b ∓ √Δ, the larger in size
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = np.where(qa > 0, big / (2.0 * qa), np.where(qb != 0, -qc / qb, np.inf))
        r2 = np.where(big != 0, 2.0 * qc / big, 0.0)      # big = 0: a double root at 0
    return real, r1, r2


def needs_scale(batch: QPBatch, x: FloatArray, speed: float | FloatArray) -> NDArray[np.bool_]:
    """Which robots' ``x`` (k, 2) [m/s] :func:`sampled_scale` could scale below 1.

    Where every constraint row holds with room to spare (``∇ĝ·x < b_c`` beyond
    rounding) and ``‖x‖ < v``, the row implies the exact condition with room, so the
    largest ``s`` is 1; the others (a row tight or broken, a solution longer than the
    speed limit ``speed`` (k,) or one number, a non-finite one) need the quadratic.
    """
    con = batch.kinds == CONSTRAINT_ROW
    a = batch.gx * x[:, 0:1] + batch.gy * x[:, 1:2]
    tight = con & (a >= batch.h - 1e-9 * (np.abs(batch.h) + np.abs(a)))
    norm = np.hypot(x[:, 0], x[:, 1])
    return np.asarray(tight.any(axis=1) | ~(norm < np.asarray(speed) * (1.0 - 1e-9))
                      | ~np.isfinite(norm))


def sampled_scale(batch: QPBatch, x: FloatArray) -> FloatArray:
    """The largest ``s ∈ [0, 1]`` (k,) for which ``s·x`` keeps every sampled condition.

    For each constraint row, with ``a = ∇ĝ·x`` (``+ λ‖x‖`` with a margin's gradient
    term, :class:`RowPlan`) and ``w = ‖x‖²``, the bound
    ``ĝ + 2dt·s·a + 2L·dt²·s²·w ≤ T_c`` (exact for a range constraint) holds on an
    interval of ``s``: ``[0, s⁺]`` where ``ĝ ≤ T_c`` (then ``s = 0`` always works), and
    ``[s⁻, s⁺]`` away from 0 where the view already breaks the condition (noise) and
    moving along ``x`` restores it. ``s`` is the largest point of the intersection of the
    rows' intervals and ``[0, 1]``; where that is empty, 0: the robot stands still.

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.45]]))
    >>> batch = qf.qp.build_batch(net, views, dt=0.05, safety="sampled")
    >>> s = qf.qp.sampled_scale(batch, batch.u_nom)
    >>> bool(((0.0 <= s) & (s <= 1.0)).all())
    True
    """
    rows = batch.sampled
    if rows is None:
        raise InvalidInputError("sampled_scale needs a batch built with safety='sampled'")
    dt = rows.dt
    con = batch.kinds == CONSTRAINT_ROW
    a = batch.gx * x[:, 0:1] + batch.gy * x[:, 1:2]
    w = np.einsum("ij,ij->i", x, x)[:, None]
    if rows.grad_error is not None:
        a = a + rows.grad_error * np.sqrt(w)                 # ∇ĝ·x + λ‖x‖
    qa = 2.0 * rows.curvature * dt * dt * w
    qb = 2.0 * dt * a
    qc = np.where(con, batch.gval - rows.bound, -1.0)
    real, r1, r2 = stable_roots(qa, qb, qc)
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
