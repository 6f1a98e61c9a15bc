"""The candidate rows of one step's close pairs: a team's ``Collisions`` as collision edges."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..model.network import Network
from ..model.obstacles import CollisionConstraint

__all__ = ["PairRows", "pair_rows"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class PairRows:
    """The candidate rows of one step's close pairs (:class:`~qpformation.Collisions`).

    Each pair ``(a, b)`` found within the search radius
    (:attr:`~qpformation.qp.rows.RowPlan.collision_radius`) gives two candidates, one
    kept by each robot, as a :class:`~qpformation.CollisionConstraint` between them
    would (``docs/design.md``, *Collisions between every pair*).

    Attributes
    ----------
    keeper, other : ndarray of int (2p,)
        The robot that keeps each candidate and the other robot of its pair.
    g : ndarray (2p,)
        ``d² − ‖q_k − q_o‖²`` in the keeper's view, plus the margin's
        ``2ε‖ê‖`` [m²].
    grad, grad_other : ndarray (2p, 2)
        ``∂g/∂q_k = 2(q_o − q_k)`` and ``∂g/∂q_o`` [m].
    lam : ndarray (2p,) or None
        The margin's gradient term ``2ε`` [m] (None without a margin).
    """

    keeper: IntArray
    other: IntArray
    g: FloatArray
    grad: FloatArray
    grad_other: FloatArray
    lam: FloatArray | None


def pair_rows(network: Network, seen: FloatArray, pairs: tuple[IntArray, IntArray],
              margin: float = 0.0) -> PairRows:
    """The :class:`PairRows` of the pairs ``(a, b)`` seen at ``seen`` (n, 2) [m].

    ``margin`` ``ε`` [m] is the bound on a view's error; the terms are the
    :meth:`~qpformation.CollisionConstraint.view_margin` of a collision edge.
    """
    col = network.collisions
    a, b = pairs
    keeper = np.concatenate([a, b]).astype(np.intp)
    other = np.concatenate([b, a]).astype(np.intp)
    e = seen[keeper] - seen[other]                               # q_k − q_o
    d2 = col.min_distance ** 2
    g = d2 - np.einsum("ij,ij->i", e, e)
    lam = None
    if margin > 0:
        vm = CollisionConstraint("a", "b", col.min_distance,
                                 col.critical_distance).view_margin(margin)
        g = g + vm.constant + vm.slope * np.sqrt(np.maximum(vm.offset - g, 0.0))
        lam = np.full(len(g), vm.gradient)
    return PairRows(keeper, other, g, -2.0 * e, 2.0 * e, lam)
