"""The exact backend: the closed-form optimum of the 2-variable QP.

``min ½ uᵀPu + qᵀu  s.t.  A u ≤ b`` with ``P`` (2, 2) symmetric positive definite
has its optimum at a point where at most two rows are active (in the plane, a vertex
is fixed by two rows). The backend enumerates the active sets in the order ∅, each
single row, each pair of rows, and returns the first candidate that satisfies the KKT
conditions (primal feasibility and ``λ ≥ 0``; stationarity holds by construction).
For a strictly convex QP that point is the unique optimum, so the backend is the
reference the other backends are tested against. No candidate means the rows are
infeasible.

:func:`solve_batch` does this for many robots at once on padded arrays
(stage by stage, each stage only on the robots the previous ones left unsolved);
:func:`project` is the fast path for ``P = I`` (a projection), with
:func:`project_xy` its form on the rows' component arrays (the form
:class:`~qpformation.qp.QPBatch` keeps); :func:`solve_many` is what the one solve path
(:func:`~qpformation.qp.solve_batch`) calls; :func:`solve_single` is the pure-Python
version for one problem.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInputError
from .status import QPStatus

__all__ = ["ExactBackend", "project_xy", "solve_batch", "solve_many", "solve_single"]

FloatArray = NDArray[np.float64]

_TOL = 1e-9
_EPS = 1e-14


def _tol(b: FloatArray) -> FloatArray:
    return _TOL * (1.0 + np.abs(b))


def solve_batch(P: FloatArray, q: FloatArray, A: FloatArray, b: FloatArray
                ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Solve ``k`` 2-variable QPs at once.

    Parameters
    ----------
    P : ndarray (k, 2, 2)
        Symmetric positive definite Hessians.
    q : ndarray (k, 2)
    A : ndarray (k, R, 2)
        Rows (padding: zero rows with ``b > 0``).
    b : ndarray (k, R)

    Returns
    -------
    x : ndarray (k, 2)
        Optima (NaN where infeasible).
    z : ndarray (k, R)
        Duals ``λ ≥ 0`` (0 for inactive rows).
    found : ndarray of bool (k,)
        False where no KKT point exists (the rows are infeasible).
    """
    k, R = b.shape
    x = np.full((k, 2), np.nan)
    z = np.zeros((k, R))
    found = np.zeros(k, dtype=bool)
    if k == 0:
        return x, z, found
    det = P[:, 0, 0] * P[:, 1, 1] - P[:, 0, 1] * P[:, 1, 0]
    Hi = np.empty_like(P)
    Hi[:, 0, 0] = P[:, 1, 1] / det
    Hi[:, 1, 1] = P[:, 0, 0] / det
    Hi[:, 0, 1] = -P[:, 0, 1] / det
    Hi[:, 1, 0] = -P[:, 1, 0] / det
    u0 = -np.einsum("kab,kb->ka", Hi, q)
    tol = _tol(b)
    viol0 = np.einsum("kra,ka->kr", A, u0) - b
    ok = (viol0 <= tol).all(axis=1)
    x[ok] = u0[ok]
    found[ok] = True
    rest = np.flatnonzero(~ok)
    if len(rest) == 0 or R == 0:
        return x, z, found
    # one active row j: u = u0 − λ H⁻¹a_j, λ = (a_j·u0 − b_j) / (a_jᵀ H⁻¹ a_j)
    As, bs, ts = A[rest], b[rest], tol[rest]
    W = np.einsum("kab,krb->kra", Hi[rest], As)
    s = np.einsum("kra,kra->kr", As, W)
    good = s > _EPS
    lam = np.where(good, viol0[rest] / np.where(good, s, 1.0), -1.0)
    X = u0[rest][:, None, :] - lam[..., None] * W
    V = np.einsum("kja,kca->kcj", As, X) - bs[:, None, :]
    feas = good & (lam >= -_TOL) & (V <= ts[:, None, :]).all(axis=2)
    hit = feas.any(axis=1)
    if hit.any():
        j = np.argmax(feas[hit], axis=1)
        rows = rest[hit]
        x[rows] = X[hit, j]
        z[rows, j] = np.maximum(lam[hit, j], 0.0)
        found[rows] = True
    rest = rest[~hit]
    if len(rest) == 0 or R < 2:
        return x, z, found
    # two active rows (j, l): the vertex a_j·u = b_j, a_l·u = b_l; Mᵀλ = −(Pu + q)
    J, L = _pairs(R)
    As, bs, ts = A[rest], b[rest], tol[rest]
    a1, a2 = As[:, J], As[:, L]
    b1, b2 = bs[:, J], bs[:, L]
    dt = a1[..., 0] * a2[..., 1] - a1[..., 1] * a2[..., 0]
    scale = np.sqrt(np.einsum("kpa,kpa->kp", a1, a1) * np.einsum("kpa,kpa->kp", a2, a2))
    good = np.abs(dt) > 1e-12 * np.maximum(scale, _EPS)
    dd = np.where(good, dt, 1.0)
    ux = (b1 * a2[..., 1] - b2 * a1[..., 1]) / dd
    uy = (a1[..., 0] * b2 - a2[..., 0] * b1) / dd
    U = np.stack([ux, uy], axis=-1)
    r = -(np.einsum("kab,kpb->kpa", P[rest], U) + q[rest][:, None, :])
    l1 = (r[..., 0] * a2[..., 1] - r[..., 1] * a2[..., 0]) / dd
    l2 = (a1[..., 0] * r[..., 1] - a1[..., 1] * r[..., 0]) / dd
    V = np.einsum("kja,kpa->kpj", As, U) - bs[:, None, :]
    feas = good & (l1 >= -_TOL) & (l2 >= -_TOL) & (V <= ts[:, None, :]).all(axis=2)
    hit = feas.any(axis=1)
    if hit.any():
        p = np.argmax(feas[hit], axis=1)
        rows = rest[hit]
        x[rows] = U[hit, p]
        z[rows, J[p]] = np.maximum(l1[hit, p], 0.0)
        z[rows, L[p]] = np.maximum(l2[hit, p], 0.0)
        found[rows] = True
    return x, z, found


def project_xy(u0: FloatArray, gx: FloatArray, gy: FloatArray, h: FloatArray
               ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Projections of ``u0`` onto ``{G u ≤ h}`` for ``k`` robots at once (``P = I``).

    The fast path of the filter's own QPs, ``min ½‖u − u0‖²``, the rows given by their
    components ``gx``, ``gy`` (k, g) (padding: zero rows with ``h > 0``): the active
    sets are enumerated (∅, one row, two rows) and the first candidate that satisfies
    the KKT conditions is the optimum; a robot with no candidate has infeasible rows
    (``found = False``). Returns ``x`` (k, 2) [m/s] (NaN where infeasible), the duals
    ``z`` (k, g) and ``found`` (k,).

    For one active row ``j`` the projection is ``u0 − λ_j a_j`` with
    ``λ_j = (a_j·u0 − h_j)/‖a_j‖²``, and it keeps row ``l`` iff
    ``(a_l·u0 − h_l) − λ_j (a_l·a_j) ≤ tol`` (the rows' Gram matrix), so every
    single-row candidate of every robot is checked in one pass.

    Parameters
    ----------
    u0 : ndarray (k, 2)
        Points to project [m/s].
    gx, gy : ndarray (k, g)
        First and second components of the rows (padding: 0 with ``h > 0``).
    h : ndarray (k, g)

    Returns
    -------
    x, z, found
        As :func:`project`.
    """
    k, R = h.shape
    if k == 0 or R == 0:
        return u0.copy(), np.zeros((k, R)), np.ones(k, dtype=bool)
    # slot-major copies (R, k): reductions over the few slots of each robot then run
    # along contiguous memory, which is several times faster for narrow batches
    GX, GY, H = gx.T.copy(), gy.T.copy(), h.T.copy()
    tolT = _TOL * (1.0 + np.abs(H))
    viol = GX * u0[:, 0]
    viol += GY * u0[:, 1]
    viol -= H                                                     # a·u0 − h
    ok: NDArray[np.bool_] = np.asarray((viol <= tolT).all(axis=0))
    if ok.all():
        return u0.copy(), np.zeros((k, R)), ok
    nn = GX * GX
    nn += GY * GY
    good = nn > _EPS
    lam = viol / np.where(good, nn, 1.0)                          # λ_j of row j alone
    V = GX[:, None, :] * GX[None, :, :]                           # (j, l, k): a_j·a_l
    V += GY[:, None, :] * GY[None, :, :]
    V *= lam[:, None, :]
    np.subtract(viol[None, :, :], V, out=V)                       # row l at candidate j
    feas = (V <= tolT[None, :, :]).all(axis=1)
    feas &= good
    feas &= lam >= -_TOL
    feas &= ~ok
    hit = feas.any(axis=0)
    j = np.argmax(feas, axis=0)
    ar = np.arange(k)
    lj = np.where(hit, lam[j, ar], 0.0)                           # 0: u0 itself (ok)
    x = np.empty((k, 2))
    x[:, 0] = u0[:, 0] - lj * GX[j, ar]
    x[:, 1] = u0[:, 1] - lj * GY[j, ar]
    z = np.zeros((k, R))
    z[ar, j] = np.maximum(lj, 0.0)
    found = ok | hit
    if found.all():                                   # the common case: no vertex needed
        return x, z, found
    rest = np.flatnonzero(~found)
    if R < 2:
        x[rest] = np.nan
        return x, z, found
    # two rows (j, l): their vertex, λ = M⁻ᵀ (u0 − x) ≥ 0; only the pairs of two
    # non-zero rows (a zero row, padding, has no vertex with another: its determinant
    # is 0), and every row checked only at the vertices with non-negative duals (the
    # others cannot be optima): the numbers of checking every pair at every row,
    # without the (k, pairs, g) arrays that dominate wide batches (a crowd's pairs)
    J, L = _pairs(R)
    gxs, gys, hs = gx.take(rest, axis=0), gy.take(rest, axis=0), h.take(rest, axis=0)
    ts = tolT[:, rest].T
    real = (gxs != 0) | (gys != 0)
    cr, cp = np.nonzero(real[:, J] & real[:, L])
    cj, cl = J[cp], L[cp]
    a1x, a1y, a2x, a2y = gxs[cr, cj], gys[cr, cj], gxs[cr, cl], gys[cr, cl]
    b1, b2 = hs[cr, cj], hs[cr, cl]
    dt = a1x * a2y - a1y * a2x
    scale = np.sqrt((a1x * a1x + a1y * a1y) * (a2x * a2x + a2y * a2y))
    good2 = np.abs(dt) > 1e-12 * np.maximum(scale, _EPS)
    dd = np.where(good2, dt, 1.0)
    X = (b1 * a2y - b2 * a1y) / dd
    Y = (a1x * b2 - a2x * b1) / dd
    rx, ry = u0[rest[cr], 0] - X, u0[rest[cr], 1] - Y
    l1 = (rx * a2y - ry * a2x) / dd
    l2 = (a1x * ry - a1y * rx) / dd
    keep = np.flatnonzero(good2 & (l1 >= -_TOL) & (l2 >= -_TOL))
    kr = cr[keep]
    V = gxs[kr] * X[keep][:, None] + gys[kr] * Y[keep][:, None] - hs[kr]
    keep = keep[(V <= ts[kr]).all(axis=1)]
    hit2 = np.zeros(len(rest), dtype=bool)
    if len(keep):
        hr, first = np.unique(cr[keep], return_index=True)   # each robot's first vertex
        f = keep[first]
        rows = rest[hr]
        x[rows, 0], x[rows, 1] = X[f], Y[f]
        z[rows, cj[f]] = np.maximum(l1[f], 0.0)
        z[rows, cl[f]] = np.maximum(l2[f], 0.0)
        found[rows] = True
        hit2[hr] = True
    x[rest[~hit2]] = np.nan
    return x, z, found


_PAIRS: dict[int, tuple[NDArray[np.intp], NDArray[np.intp]]] = {}


def _pairs(R: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    p = _PAIRS.get(R)
    if p is None:
        p = _PAIRS[R] = np.triu_indices(R, 1)
    return p


def solve_single(P: Any, q: Any, A: Any, b: Any
                 ) -> tuple[list[float] | None, list[float], bool]:
    """Pure-Python exact solve of one 2-variable QP (same method as :func:`solve_batch`).

    Parameters
    ----------
    P : (2, 2) nested sequence; q : (2,); A : (r, 2); b : (r,)

    Returns
    -------
    x : list of 2 floats or None
    z : list of r floats
    found : bool
    """
    p00, p01 = float(P[0][0]), float(P[0][1])
    p10, p11 = float(P[1][0]), float(P[1][1])
    q0, q1 = float(q[0]), float(q[1])
    rows = [(float(a[0]), float(a[1])) for a in A]
    bb = [float(v) for v in b]
    r = len(bb)
    tol = [_TOL * (1.0 + abs(v)) for v in bb]
    det = p00 * p11 - p01 * p10
    h00, h01, h10, h11 = p11 / det, -p01 / det, -p10 / det, p00 / det
    x0 = -(h00 * q0 + h01 * q1)
    y0 = -(h10 * q0 + h11 * q1)
    viol = [ax * x0 + ay * y0 - bv for (ax, ay), bv in zip(rows, bb)]
    z = [0.0] * r
    if all(vv <= t for vv, t in zip(viol, tol)):
        return [x0, y0], z, True
    for j in range(r):
        ax, ay = rows[j]
        wx, wy = h00 * ax + h01 * ay, h10 * ax + h11 * ay
        s = ax * wx + ay * wy
        if s <= _EPS or viol[j] < -_TOL:
            continue
        lam = viol[j] / s
        x, y = x0 - lam * wx, y0 - lam * wy
        if all(cx * x + cy * y - bv <= t for (cx, cy), bv, t in zip(rows, bb, tol)):
            z[j] = lam
            return [x, y], z, True
    for j in range(r):
        ax, ay = rows[j]
        for m in range(j + 1, r):
            cx, cy = rows[m]
            d = ax * cy - ay * cx
            if abs(d) <= 1e-12 * max(((ax * ax + ay * ay) * (cx * cx + cy * cy)) ** 0.5, _EPS):
                continue
            x = (bb[j] * cy - bb[m] * ay) / d
            y = (ax * bb[m] - cx * bb[j]) / d
            rx = -(p00 * x + p01 * y + q0)
            ry = -(p10 * x + p11 * y + q1)
            l1 = (rx * cy - ry * cx) / d
            l2 = (ax * ry - ay * rx) / d
            if l1 < -_TOL or l2 < -_TOL:
                continue
            if all(ex * x + ey * y - bv <= t for (ex, ey), bv, t in zip(rows, bb, tol)):
                z[j], z[m] = max(l1, 0.0), max(l2, 0.0)
                return [x, y], z, True
    return None, z, False


#: From this many robots on, :func:`solve_many` solves the robots with at most one
#: constraint row in a batch two columns wide and the others apart.
SPLIT_MIN = 512


def _split_xy(u0: FloatArray, gx: FloatArray, gy: FloatArray, h: FloatArray,
              counts: NDArray[np.intp]) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """:func:`project_xy` on a large batch split by row width.

    The padded width is that of the robot with the most rows; with many robots the
    work grows with it (``k·g²``), so the robots with at most one constraint row
    (``counts`` (k,), packed first, the positivity slot last) are solved two columns
    wide (their row and the positivity slot), the others apart.
    """
    k, g = h.shape
    if k < SPLIT_MIN or g <= 2:
        return project_xy(u0, gx, gy, h)
    narrow = counts <= 1
    if narrow.all() or not narrow.any():
        return project_xy(u0, gx, gy, h)
    cols = np.array([0, g - 1])
    nr, wr = np.flatnonzero(narrow), np.flatnonzero(~narrow)
    x = np.empty((k, 2))
    z = np.zeros((k, g))
    found = np.empty(k, dtype=bool)
    xn, zn, fn = project_xy(u0.take(nr, axis=0), gx.take(nr, axis=0)[:, cols],
                            gy.take(nr, axis=0)[:, cols], h.take(nr, axis=0)[:, cols])
    x[nr], found[nr] = xn, fn
    z[nr[:, None], cols] = zn
    xw, zw, fw = project_xy(u0.take(wr, axis=0), gx.take(wr, axis=0), gy.take(wr, axis=0),
                            h.take(wr, axis=0))
    x[wr], z[wr], found[wr] = xw, zw, fw
    return x, z, found


def solve_many(P: FloatArray | None, u0: FloatArray, gx: FloatArray, gy: FloatArray,
               h: FloatArray, counts: NDArray[np.intp] | None = None
               ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """``k`` problems ``min ½ uᵀPu − u0ᵀu  s.t.  gx·u_x + gy·u_y ≤ h`` at once.

    With ``P`` None (the identity, the filter's own problems) the optima are the
    projections of ``u0``, found by :func:`project_xy` (split by width, see
    :func:`_split_xy`); with a ``P`` (k, 2, 2) (the relaxed positivity row's
    ``I + w â âᵀ``), the same projection after the change of variables ``v = Lᵀu``
    (``P = LLᵀ``), which keeps the duals. The projection enumerates every active set
    (∅, one row, two rows), so a robot it does not resolve has infeasible rows; only
    a ``P`` that is not positive definite goes to the general enumeration
    :func:`solve_batch`.

    Returns
    -------
    x : ndarray (k, 2)
        Optima [m/s] (NaN where infeasible).
    z : ndarray (k, g)
        Duals ``λ ≥ 0``.
    found : ndarray of bool (k,)
        False where the rows are infeasible.
    """
    k = len(h)
    if counts is None:
        counts = np.asarray((np.abs(gx) + np.abs(gy) > 0).sum(axis=1), dtype=np.intp)
    if P is None:
        x, z, found = _split_xy(u0, gx, gy, h, counts)
    else:
        P = np.asarray(P, dtype=float).reshape(k, 2, 2)
        # P = L Lᵀ (Cholesky, closed form), v = Lᵀu: min ½‖v − L⁻¹u0‖² s.t. (L⁻¹g)·v ≤ h,
        # the same duals; u = L⁻ᵀ v
        l11 = np.sqrt(P[:, 0, 0])
        l21 = P[:, 1, 0] / l11
        l22 = np.sqrt(P[:, 1, 1] - l21 * l21)
        i11, i22 = 1.0 / l11, 1.0 / l22
        i21 = -l21 * i11 * i22                                   # L⁻¹ = [[i11, 0], [i21, i22]]
        v0 = np.stack([i11 * u0[:, 0], i21 * u0[:, 0] + i22 * u0[:, 1]], axis=1)
        wx = gx * i11[:, None]
        wy = gx * i21[:, None] + gy * i22[:, None]
        v, z, found = _split_xy(v0, wx, wy, h, counts)
        x = np.stack([i11 * v[:, 0] + i21 * v[:, 1], i22 * v[:, 1]], axis=1)
    if found.all() or P is None:
        return x, z, found
    # a P that is not positive definite (no Cholesky factor): the general enumeration
    miss = np.flatnonzero(~found & ~(np.isfinite(l22) & (l22 > 0) & (l11 > 0)))
    if len(miss):
        A = np.stack([gx[miss], gy[miss]], axis=-1)
        xm, zm, fm = solve_batch(P[miss], -u0[miss], A, h[miss])
        x[miss], z[miss], found[miss] = xm, zm, fm
    return x, z, found


class ExactBackend:
    """The exact backend behind the common interface (no options, no state)."""

    name = "exact"

    def __init__(self, **options: Any):
        if options:
            raise InvalidInputError(f"the exact backend takes no options, got {sorted(options)}")

    def solve(self, P: FloatArray, q: FloatArray, A: FloatArray, b: FloatArray,
              key: Any = None) -> tuple[FloatArray | None, FloatArray | None, QPStatus]:
        """Solve one problem; status ``OPTIMAL`` or ``INFEASIBLE``."""
        x, z, found = solve_single(P, q, A, b)
        if not found or x is None:
            return None, None, QPStatus.INFEASIBLE
        return np.array(x), np.array(z), QPStatus.OPTIMAL

    def solve_many(self, P: FloatArray | None, u0: FloatArray, gx: FloatArray,
                   gy: FloatArray, h: FloatArray, keys: Any = None,
                   counts: NDArray[np.intp] | None = None
                   ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """All problems at once (:func:`solve_many`); ``keys`` are not needed."""
        return solve_many(P, u0, gx, gy, h, counts)
