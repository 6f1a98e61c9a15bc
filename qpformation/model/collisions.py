"""Collision avoidance as a property of the team: every pair of robots kept apart.

:class:`Collisions` keeps every pair of robots of a scenario at least ``d`` apart,

.. math:: g_{ij} = d^2 - \\|q_i - q_j\\|^2 \\le 0 \\quad\\text{for every pair } i \\ne j,

the :class:`~qpformation.CollisionConstraint` of *Worlds with obstacles*
(``docs/design.md``) for every pair, without listing the pairs: each step the pairs
that could come within ``d`` of each other before the next sample are found with a
spatial index (:func:`close_pairs`, ``scipy.spatial.cKDTree``), so the cost grows
with the robots and their near neighbours, not with ``n²``. Which pairs those are,
and why a pair left out cannot touch within the step, is *Collisions between every
pair* in ``docs/design.md``; :meth:`Collisions.search_radius` is the radius.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from .. import _validate as v
from ..errors import CollisionStartError, InvalidInputError, SensingRadiusError

__all__ = ["SEARCH_SLACK", "Collisions", "close_pairs", "sidestep"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: What the neighbour search adds to its radius beyond the two robots' travel [m]:
#: room for the rounding of positions (``2⁻⁵³`` of coordinates up to 10⁹ m is
#: about 10⁻⁷ m) so that a pair found outside it ends the step strictly apart.
SEARCH_SLACK = 1e-6


@v.checked_arguments
@dataclass(frozen=True)
class Collisions:
    """Every pair of robots kept at least ``min_distance`` apart.

    Parameters
    ----------
    min_distance : float
        ``d`` [m]: two robots closer than this overlap (for discs of radius ``ρ``,
        ``d = 2ρ``).
    critical_distance : float
        ``d_c > d`` [m]: a pair closer than this is critical,
        ``δ = d² − d_c²`` [m²] (the threshold of the pair's ``g``).
    sensing_radius : float, optional
        How far each robot sees its neighbours [m]. The guarantee needs at least
        :meth:`search_radius`; a shorter one is refused when a controller is reset
        for a period (:class:`~qpformation.errors.SensingRadiusError`). None: the robots
        see as far as the guarantee needs.
    sidestep : float
        The liveness rule's largest turn [rad, ≥ 0; 0: off]: a robot with a critical
        neighbour ahead turns its nominal clockwise by up to ``sidestep``, by how
        deep in the critical band the nearest such neighbour is (:func:`sidestep`,
        ``docs/design.md``, *Liveness*). It changes the nominal only, never the rows.

    Raises
    ------
    InvalidInputError
        ``min_distance ≤ 0``, ``critical_distance ≤ min_distance``, a negative
        ``sidestep`` or a non-positive ``sensing_radius``; the message names the field.

    Examples
    --------
    >>> import qpformation as qf
    >>> keep = qf.Collisions(min_distance=0.4, critical_distance=0.6)
    >>> sc = qf.scenarios.circle_swap(n=6).replace(collisions=keep)
    >>> sc.collisions.min_distance
    0.4
    """

    min_distance: float
    critical_distance: float
    sensing_radius: float | None = None
    sidestep: float = 0.0

    def __post_init__(self) -> None:
        d = v.real(self.min_distance, "Collisions.min_distance", positive=True)
        dc = v.real(self.critical_distance, "Collisions.critical_distance", positive=True)
        if dc <= d:
            raise InvalidInputError(
                f"Collisions.critical_distance ({dc}) must be larger than min_distance "
                f"({d}): the critical band lies outside the collision distance")
        object.__setattr__(self, "min_distance", d)
        object.__setattr__(self, "critical_distance", dc)
        if self.sensing_radius is not None:
            object.__setattr__(self, "sensing_radius", v.real(
                self.sensing_radius, "Collisions.sensing_radius", positive=True))
        object.__setattr__(self, "sidestep", v.real(self.sidestep, "Collisions.sidestep",
                                                    nonnegative=True))

    @property
    def delta(self) -> float:
        """``δ = d² − d_c²`` [m²] (< 0)."""
        return self.min_distance ** 2 - self.critical_distance ** 2

    def search_radius(self, dt: float, reach: float, margin: float = 0.0) -> float:
        """The radius [m] within which a pair must get rows for the step to be safe.

        .. math:: R = \\max(d_c,\\; d + 2\\,dt\\,\\bar v + 2\\epsilon) + s

        ``dt`` the control period [s], ``reach`` ``v̄``, the largest speed of a
        robot's reference point over a step [m/s] (``v(1 + ρ)``, *Robots that turn*),
        ``margin`` ``ε`` the bound on a view's error [m], and ``s``
        :data:`SEARCH_SLACK`. A pair farther apart than ``R`` in the robots' views
        ends the step farther apart than ``d`` (``docs/design.md``, *Collisions
        between every pair*); the critical distance is included so that every
        critical pair is seen.
        """
        travel = self.min_distance + 2.0 * dt * reach + 2.0 * margin
        return max(self.critical_distance, travel) + SEARCH_SLACK

    def check_sensing(self, dt: float, reach: float, margin: float = 0.0) -> None:
        """Refuse a ``sensing_radius`` shorter than :meth:`search_radius`.

        Raises
        ------
        SensingRadiusError
            Naming the radius asked for, the one needed and what it is made of.
        """
        need = self.search_radius(dt, reach, margin)
        if self.sensing_radius is not None and self.sensing_radius < need:
            raise SensingRadiusError(
                f"Collisions.sensing_radius ({self.sensing_radius:g} m) is too short for the "
                f"guarantee: a robot must see every neighbour within {need:.6g} m "
                f"(min_distance {self.min_distance:g} m + 2 × dt {dt:g} s × speed "
                f"{reach:g} m/s + 2 × margin {margin:g} m, or the critical distance "
                f"{self.critical_distance:g} m if larger)")

    def check_start(self, positions: FloatArray, robots: Sequence[str]) -> None:
        """Refuse robots that start closer than ``min_distance`` (``g ≥ 0``).

        Raises
        ------
        CollisionStartError
            Naming the first such pair, their distance and how many more.
        """
        a, b = close_pairs(positions, self.min_distance)
        if len(a):
            dist = float(np.linalg.norm(positions[a[0]] - positions[b[0]]))
            more = f" (and {len(a) - 1} more pairs)" if len(a) > 1 else ""
            raise CollisionStartError(
                f"robots {robots[int(a[0])]!r} and {robots[int(b[0])]!r} start {dist:.6g} m "
                f"apart, not farther than Collisions.min_distance "
                f"{self.min_distance:g} m{more}: they overlap")

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        return {"min_distance": self.min_distance,
                "critical_distance": self.critical_distance,
                "sensing_radius": self.sensing_radius, "sidestep": self.sidestep}


def close_pairs(positions: FloatArray, radius: float) -> tuple[IntArray, IntArray]:
    """Every pair ``i < j`` with ``‖q_i − q_j‖ ≤ radius``, by a k-d tree.

    Parameters
    ----------
    positions : ndarray (n, 2)
        Positions [m].
    radius : float
        Search radius [m].

    Returns
    -------
    a, b : ndarray of int (p,)
        The pairs' rows, ``a < b``, sorted by ``a`` then ``b``.
    """
    q = np.asarray(positions, dtype=float)
    if len(q) < 2:
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty.copy()
    pairs = cKDTree(q).query_pairs(float(radius), output_type="ndarray")
    if not len(pairs):
        empty = np.zeros(0, dtype=np.intp)
        return empty, empty.copy()
    pairs = np.sort(pairs, axis=1)
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    pairs = pairs[order]
    return pairs[:, 0].astype(np.intp), pairs[:, 1].astype(np.intp)


def sidestep(u: FloatArray, positions: FloatArray, pairs: tuple[IntArray, IntArray],
             collisions: Collisions) -> FloatArray:
    r"""The liveness rule: each robot turns its nominal right, the more the closer it is blocked.

    For robot ``i`` with nominal ``u_i`` and the neighbours ``j`` of pairs closer than
    ``d_c`` that lie ahead of it (``u_i·e_ij > 0``, ``e_ij`` the unit vector from ``i``
    to ``j``),

    .. math:: u_i \leftarrow R(-\theta_i)\,u_i, \qquad
              \theta_i = s\,\max_j w_{ij}, \qquad
              w_{ij} = \min\Big(1, \frac{d_c - \|q_i - q_j\|}{d_c - d}\Big)

    (``s``: :attr:`Collisions.sidestep` [rad]; ``R(−θ)`` a clockwise rotation),
    ``docs/design.md``, *Liveness*. Every robot turns the same way, so a symmetric
    jam turns into a roundabout; only the nominal changes, the rows are the filter's.

    Parameters
    ----------
    u : ndarray (n, 2)
        Nominal commands [m/s].
    positions : ndarray (n, 2)
        Positions [m] (each robot's own and its view of its neighbours).
    pairs : (ndarray of int, ndarray of int)
        Close pairs (:func:`close_pairs`), a superset of those within ``d_c``.
    collisions : Collisions

    Returns
    -------
    ndarray (n, 2)
        The nominal with the rule applied (``u`` itself where the rule is off).
    """
    s = collisions.sidestep
    a, b = pairs
    if s <= 0 or not len(a):
        return u
    keeper = np.concatenate([a, b])
    other = np.concatenate([b, a])
    e = positions[other] - positions[keeper]
    dist = np.sqrt(np.einsum("ij,ij->i", e, e))
    d, dc = collisions.min_distance, collisions.critical_distance
    ahead = (dist < dc) & (np.einsum("ij,ij->i", u[keeper], e) > 0)
    w = np.zeros(len(u))
    np.maximum.at(w, keeper[ahead], np.minimum(1.0, (dc - dist[ahead]) / (dc - d)))
    theta = -s * w
    c, sn = np.cos(theta), np.sin(theta)
    return np.stack([c * u[:, 0] - sn * u[:, 1], sn * u[:, 0] + c * u[:, 1]], axis=1)
