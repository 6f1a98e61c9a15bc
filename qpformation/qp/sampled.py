"""The sampled-time condition's bound T_c, its rounding margin and its exact scale-back."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInputError
from .problem import QPBatch
from .status import CONSTRAINT_ROW  # noqa: E402

__all__ = [
    "GIVE_RECOVERY", "ROUNDOFF", "rounding_margin", "sampled_bound", "sampled_scale",
    "stable_roots",
]


FloatArray = NDArray[np.float64]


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
    without give (``docs/design.md``, *The sampled-time filter*).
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
