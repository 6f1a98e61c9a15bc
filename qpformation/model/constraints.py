"""Configuration-space constraints of the constraint graph (paper §IV).

A constraint edge ``(source i, target j)`` carries a convex inequality
``g(q_i, q_j) <= 0`` that the *target* robot ``j`` must keep, and a threshold
``delta < 0``. The three regions are

.. math::
    \\text{safe: } g < \\delta, \\qquad \\text{critical: } \\delta \\le g < 0,
    \\qquad \\text{unsafe: } g \\ge 0,

and a constraint is *active* when ``g >= delta``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from .. import limits
from ..errors import (
    ConstraintFunctionError,
    InvalidInputError,
    QPFormationError,
)

__all__ = ["Constraint", "RangeConstraint", "Region", "ViewMargin", "region"]

FloatArray = NDArray[np.float64]


class Region:
    """Names of the three regions of a constraint (paper Fig. 2).

    Examples
    --------
    >>> from qpformation.model import Region, region
    >>> region(-0.5, delta=-0.87) == Region.CRITICAL
    True
    """

    SAFE = "safe"
    CRITICAL = "critical"
    UNSAFE = "unsafe"


def region(g: float, delta: float) -> str:
    """Return the region of a constraint value.

    Parameters
    ----------
    g : float
        Constraint value ``g(q_i, q_j)`` [constraint units, m² for range].
    delta : float
        Threshold ``δ < 0`` [same units].

    Raises
    ------
    InvalidInputError
        ``g`` or ``delta`` is NaN (it belongs to no region).

    Examples
    --------
    >>> from qpformation.model import region
    >>> region(-1.0, -0.87), region(-0.5, -0.87), region(0.1, -0.87)
    ('safe', 'critical', 'unsafe')
    """
    if g != g or delta != delta:
        raise InvalidInputError(f"region: g ({g}) and delta ({delta}) must be numbers, not NaN")
    if g >= 0:
        return Region.UNSAFE
    if g >= delta:
        return Region.CRITICAL
    return Region.SAFE


@v.checked_arguments
@dataclass(frozen=True)
class ViewMargin:
    """How the sampled filter covers a view error of ``ε`` [m] of the other robot.

    With ``ĝ`` the value in a robot's view, the row uses ``ĝ + m`` for it, with

    .. math:: m = c + s\\,\\sqrt{\\max(o - \\hat g, 0)}

    (``c, s, o``: ``constant``, ``slope``, ``offset``), and adds ``gradient·‖u‖`` to
    ``∇ĝ·u``: ``m`` bounds ``g − ĝ`` and ``gradient`` bounds ``‖∇g − ∇ĝ‖`` (w.r.t. the
    robot's own position) over every truth within ``ε`` of the view (``docs/design.md``:
    *The sampled-time filter*, *Worlds with obstacles*).

    Attributes
    ----------
    constant : float
        [constraint units].
    slope : float
        [constraint units per √(constraint unit)].
    offset : float
        [constraint units].
    gradient : float
        [constraint units per m].

    Examples
    --------
    >>> import qpformation as qf
    >>> m = qf.RangeConstraint("R2", "R1").view_margin(0.01)
    >>> type(m).__name__, m.constant > 0
    ('ViewMargin', True)
    """

    constant: float
    slope: float = 0.0
    offset: float = 0.0
    gradient: float = 0.0


@v.checked_arguments
@dataclass(frozen=True)
class Constraint:
    """Base of the constraint edges: ``g(q_source, q_target) <= 0`` kept by ``target``.

    Subclasses implement :meth:`evaluate` on stacked positions; a graph of many
    constraints of one class is evaluated in one call of :meth:`evaluate_many`.

    Attributes
    ----------
    source : str
        The robot ``i`` that induces the constraint.
    target : str
        The robot ``j`` that must keep it (its control uses ``∂g/∂q_j``).

    Examples
    --------
    >>> import qpformation as qf
    >>> c = qf.RangeConstraint("R2", "R1", radius=1.6, critical_radius=1.3)
    >>> isinstance(c, qf.Constraint), c.label
    (True, 'R2->R1')
    """

    source: str
    target: str

    #: A constraint of one robot (``source == target``): ``g`` depends on the target's
    #: position only and ``∂g/∂q_source = 0``; the sampled filter gives it one row.
    unary: ClassVar[bool] = False
    #: Starting with ``g >= 0`` is an error, not a warning (a robot inside an obstacle
    #: or on another robot cannot be).
    hard_start: ClassVar[bool] = False

    def __post_init__(self) -> None:
        if not (type(self.source) is str and self.source and type(self.target) is str
                and self.target):                       # else say which is wrong
            v.name(self.source, f"{type(self).__name__}.source")
            v.name(self.target, f"{type(self).__name__}.target")
        if self.source == self.target and not self.unary:
            raise InvalidInputError(
                f"constraint {self.label}: a robot cannot constrain itself "
                f"(source and target are both {self.source!r})")

    @property
    def label(self) -> str:
        """Edge label ``'source->target'``."""
        return f"{self.source}->{self.target}"

    @property
    def delta(self) -> float:
        """Threshold ``δ < 0`` of the critical region."""
        raise NotImplementedError

    @property
    def curvature_bound(self) -> float | None:
        """``L``: half a bound on the joint Hessian of ``g``, ``∇²g(q_s, q_t) ⪯ 2L·I``.

        In constraint units per m² (None: unknown). For a ``g`` of the separation
        alone it is the bound of the Hessian in either robot (2 for a range
        constraint); for a convex ``g``, any bound in either robot alone. The
        sampled-time QP filter (``QPSafetyFilter(safety="sampled")``) needs it to bound
        the second-order term of ``g`` over one step (``docs/design.md``).
        """
        return None

    def evaluate(self, q_source: FloatArray, q_target: FloatArray
                 ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate ``g``, ``∂g/∂q_source`` and ``∂g/∂q_target``.

        Parameters
        ----------
        q_source, q_target : ndarray, shape (k, 2)
            Positions [m] of the source and of the target, one row per evaluation.

        Returns
        -------
        g : ndarray, shape (k,)
        grad_source, grad_target : ndarray, shape (k, 2)
        """
        raise NotImplementedError

    @classmethod
    def evaluate_many(cls, constraints: Sequence[Constraint], q_source: FloatArray,
                      q_target: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Evaluate several constraints of this class, row ``e`` for ``constraints[e]``.

        The default loops over the constraints; classes with parameters that stack
        (like :class:`RangeConstraint`) override it with one vectorised call.

        Raises
        ------
        ConstraintFunctionError
            A constraint's :meth:`evaluate` raised something other than a
            :class:`~qpformation.QPFormationError` (chained), or returned arrays of
            the wrong shape or non-finite values; the message names the edge.
        """
        k = len(constraints)
        g = np.empty(k)
        gs = np.empty((k, 2))
        gt = np.empty((k, 2))
        for e, c in enumerate(constraints):
            try:
                ge, gse, gte = c.evaluate(q_source[e:e + 1], q_target[e:e + 1])
                row = (np.asarray(ge, dtype=float).reshape(1)[0],
                       np.asarray(gse, dtype=float).reshape(2),
                       np.asarray(gte, dtype=float).reshape(2))
            except QPFormationError:
                raise
            except Exception as exc:
                raise ConstraintFunctionError(
                    f"constraint {c.label}: {type(c).__name__}.evaluate(q_source="
                    f"{q_source[e].tolist()}, q_target={q_target[e].tolist()}) failed: it must "
                    f"return g (1,), ∂g/∂q_source and ∂g/∂q_target (1, 2) "
                    f"({type(exc).__name__}: {exc})", c.label, "evaluate") from exc
            if not (np.isfinite(row[0]) and np.isfinite(row[1]).all()
                    and np.isfinite(row[2]).all()):
                raise ConstraintFunctionError(
                    f"constraint {c.label}: {type(c).__name__}.evaluate(q_source="
                    f"{q_source[e].tolist()}, q_target={q_target[e].tolist()}) returned "
                    f"values that are not finite: g = {row[0]}, ∂g/∂q_source = "
                    f"{row[1].tolist()}, ∂g/∂q_target = {row[2].tolist()}", c.label, "evaluate")
            g[e], gs[e], gt[e] = row
        return g, gs, gt

    def view_margin(self, eps: float) -> ViewMargin | None:
        """How the sampled rows cover a view error of ``eps`` [m] (:class:`ViewMargin`).

        None: unknown (the sampled filter's ``margin`` is defined for range, obstacle
        and collision constraints, and refused for others).
        """
        return None

    def give_margin(self, give: float) -> float:
        """What the keeper's sampled row adds to ``ĝ`` for a give of ``give`` [m].

        The sampled filter's ``give`` (*The sampled-time filter* in ``docs/design.md``): the
        constraint's target,
        its keeper, holds it tighter by this constant [constraint units], which leaves
        the source that much play. 0: no give (every kind but a range constraint).
        """
        return 0.0

    def distance(self, q_source: FloatArray, q_target: FloatArray) -> FloatArray:
        """Euclidean distance [m] between source and target (for metrics)."""
        return np.asarray(np.linalg.norm(q_target - q_source, axis=-1))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description (for results and experiment files)."""
        return {"type": type(self).__name__, "source": self.source, "target": self.target}


@v.checked_arguments
@dataclass(frozen=True)
class RangeConstraint(Constraint):
    """Sensing / communication range: ``g = ‖q_source − q_target‖² − r²`` (paper §IV).

    Parameters
    ----------
    source, target : str
        ``target`` keeps ``source`` within ``radius``.
    radius : float
        Range ``r`` [m]; the constraint is violated beyond it.
    critical_radius : float
        Radius ``r_c < r`` [m] where the critical region begins:
        ``δ = r_c² − r²`` [m²].

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> c = qf.RangeConstraint("R2", "R1", radius=1.6, critical_radius=1.3)
    >>> g, _, _ = c.evaluate(np.array([[0.0, 0.0]]), np.array([[0.0, 1.0]]))
    >>> g.round(2).tolist(), round(c.delta, 2)          # 1² − 1.6², 1.3² − 1.6² [m²]
    ([-1.56], -0.87)
    """

    radius: float = 1.6
    critical_radius: float = 1.3

    def __post_init__(self) -> None:
        super().__post_init__()
        r, rc = self.radius, self.critical_radius
        if type(r) is float and type(rc) is float and 0.0 < rc < r <= limits.MAX_MAGNITUDE:
            return                                      # the common case, checked fast
        r = v.real(self.radius, f"constraint {self.label}: radius", positive=True, length=True)
        rc = v.real(self.critical_radius, f"constraint {self.label}: critical_radius",
                    positive=True, length=True)
        if rc >= r:
            raise InvalidInputError(
                f"constraint {self.label}: critical_radius ({rc}) must be smaller than "
                f"radius ({r})")

    @property
    def delta(self) -> float:
        """``δ = r_c² − r²`` [m²]."""
        return float(self.critical_radius**2 - self.radius**2)

    @property
    def curvature_bound(self) -> float:
        """``L = 2`` [dimensionless]: ``∇²g = 2I`` in either robot, ``4`` jointly."""
        return 2.0

    def view_margin(self, eps: float) -> ViewMargin:
        """``m = 2rε − ε²`` [m²]: the radius ``r − ε`` in the view keeps ``r`` on the truth.

        ``g`` is convex, and the single-mover bound of the sampled rows is exact for it,
        so no gradient term is needed (*The sampled-time filter* in ``docs/design.md``).
        """
        return ViewMargin(float(2.0 * self.radius * eps - eps * eps))

    def give_margin(self, give: float) -> float:
        """``2r·give − give²`` [m²]: the keeper (the target) holds radius ``r − give``.

        Its source may then be up to ``give`` farther from it than the keeper allows
        itself, and the keeper, not the source, closes the distance (*The sampled-time
        filter* in ``docs/design.md``).

        Raises
        ------
        InvalidInputError
            ``give`` is not in ``[0, r − r_c)``: the keeper would hold the edge inside its
            critical region (or, beyond ``2r``, looser than ``r``).
        """
        band = self.radius - self.critical_radius
        if not 0.0 <= give < band:
            raise InvalidInputError(
                f"constraint {self.label}: give must be in [0, r - r_c) = [0, {band:g}) m "
                f"(radius {self.radius}, critical_radius {self.critical_radius}), got {give}")
        return float(2.0 * self.radius * give - give * give)

    def evaluate(self, q_source: FloatArray, q_target: FloatArray
                 ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``g = ‖d‖² − r²``, ``∂g/∂q_target = 2d``, ``∂g/∂q_source = −2d``, ``d = q_t − q_s``."""
        return self.evaluate_many([self] * len(q_source), q_source, q_target)

    @classmethod
    def evaluate_many(cls, constraints: Sequence[Constraint], q_source: FloatArray,
                      q_target: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Vectorised over the stacked radii."""
        r2 = np.array([c.radius**2 for c in constraints])  # type: ignore[attr-defined]
        return range_evaluate(r2, q_source, q_target)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        return {**super().to_dict(), "radius": self.radius,
                "critical_radius": self.critical_radius}




def range_evaluate(r2: FloatArray, q_source: FloatArray, q_target: FloatArray
                   ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Range constraints on stacked arrays: ``r2`` (k,) [m²], positions (k, 2) [m]."""
    d = q_target - q_source
    g = np.einsum("ij,ij->i", d, d) - r2
    grad_target = 2.0 * d
    return g, -grad_target, grad_target


