"""A car's QP in the cone of commands it realises: the batches a car is solved again in.

The sampled filter solves a car's QP without its cone rows first; where the optimum
leaves the cone, or the car is blocked in it, these batches hold the car's QP again
(``docs/design.md``, *Robots that turn*, *Cars: the commands they realise* and *A car
that cannot turn*).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInputError
from .problem import QPBatch
from .sampled import MotionBounds, cone_rows
from .status import POSITIVITY_ROW, REALISABLE_ROW, RowKind

__all__ = ["BLOCKED", "turning_batch", "with_cone"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def with_cone(batch: QPBatch, which: IntArray, side: FloatArray, ratio: FloatArray,
              nominal: FloatArray | None = None, positivity: bool = True) -> QPBatch:
    """The QPs of the cars ``which`` (batch indices) with their cone's two rows added.

    The rows ``n·u ≤ 0`` of the cone ``|u·e2| ≤ ratio·side·(u·e1)``
    (:func:`~qpformation.qp.sampled.cone_rows`, kind ``REALISABLE``) go after each car's
    constraint rows, the positivity slot stays last (padding with ``positivity``
    False); ``nominal`` (k, 2) [m/s] replaces the cars' nominal. The filter solves a
    car's QP without them first and with them only where its optimum leaves the cone:
    an optimum of fewer rows that keeps the others is the optimum of all.
    """
    rows = batch.sampled
    if rows is None or rows.cones is None:
        raise InvalidInputError("with_cone: the batch has no cars (a sampled batch of a "
                                "network with steering robots)")
    which = np.asarray(which, dtype=np.intp)
    k, width = len(which), batch.h.shape[1]
    counts = batch.constraint_counts()[which]
    new_width = max(width, int(counts.max(initial=0)) + 3)

    def widen(a: NDArray[Any], fill: Any) -> NDArray[Any]:
        out = np.full((k, new_width), fill, dtype=a.dtype)
        out[:, :width - 1] = a[which, :width - 1]
        out[:, -1] = a[which, -1]                      # the positivity slot stays last
        return out

    gx, gy, h = widen(batch.gx, 0.0), widen(batch.gy, 0.0), widen(batch.h, 1.0)
    kinds = widen(batch.kinds, int(RowKind.PADDING))
    edges, gval = widen(batch.edges, -1), widen(batch.gval, 0.0)
    src = None if batch.source_side is None else widen(batch.source_side, False)
    heading = rows.cones[1][which]
    idx = np.arange(k)
    for r0, normal in zip((counts, counts + 1), cone_rows(heading, side, ratio)):
        gx[idx, r0], gy[idx, r0], h[idx, r0] = normal[:, 0], normal[:, 1], 0.0
        kinds[idx, r0] = REALISABLE_ROW
    if not positivity:
        pos = kinds[:, -1] == POSITIVITY_ROW
        gx[pos, -1], gy[pos, -1], h[pos, -1] = 0.0, 0.0, 1.0
        kinds[pos, -1] = int(RowKind.PADDING)
    sampled = replace(rows, bound=widen(rows.bound, np.inf),
                      curvature=widen(rows.curvature, 0.0),
                      grad_error=None if rows.grad_error is None
                      else widen(rows.grad_error, 0.0),
                      cones=(rows.cones[0][which], heading, np.asarray(side, dtype=float),
                             np.asarray(ratio, dtype=float)))
    return QPBatch(batch.rows_of[which], batch.u_nom[which] if nominal is None else nominal,
                   gx, gy, h, kinds, edges, gval, src, batch.modes[which],
                   None if batch.P is None else batch.P[which], sampled, counts + 2)


#: A car's filtered command shorter than this share of its nominal motion counts as
#: blocked in its cone, and the other cone is tried (:func:`turning_batch`).
BLOCKED = 0.05


def turning_batch(batch: QPBatch, which: IntArray, motion: MotionBounds
                  ) -> tuple[QPBatch, IntArray] | None:
    """The QPs of blocked cars in the other cone, with the turn they need as nominal.

    A car can turn only by moving; where every command of the cone its nominal
    chose would break a row, it stands still and never turns. The other cone turns
    it the same way (its heading turns towards the lateral side of the command,
    forward or in reverse): these QPs keep each car's constraint rows (the
    positivity row is dropped: a manoeuvre may move away from the goal for a step)
    and the other cone's rows (:func:`with_cone`), with as nominal the edge of that
    cone on its nominal's lateral side at its nominal's speed. ``which`` are batch
    indices of cars; the result holds those with another cone (a car without a
    reverse cone has none), and their batch indices.
    """
    rows = batch.sampled
    if rows is None or rows.cones is None:
        return None
    steers, heading, side, _ = rows.cones
    which = np.asarray(which, dtype=np.intp)
    net_rows = batch.rows_of[which]
    other = np.where(side[which] > 0, motion.reverse[net_rows], motion.forward[net_rows])
    keep = steers[which] & (other >= 0)
    which, other = which[keep], other[keep]
    if not len(which):
        return None
    new_side = -side[which]
    th = heading[which]
    u0 = batch.u_nom[which]
    c, s = np.cos(th), np.sin(th)
    lateral = np.where(u0[:, 1] * c - u0[:, 0] * s >= 0, 1.0, -1.0)
    speed = np.hypot(u0[:, 0], u0[:, 1])
    k = 1.0 / np.sqrt(1.0 + other * other)
    a, b = new_side * k * speed, lateral * other * k * speed    # the cone's edge (body)
    nominal = np.stack([a * c - b * s, a * s + b * c], axis=1)
    return with_cone(batch, which, new_side, other, nominal, positivity=False), which
