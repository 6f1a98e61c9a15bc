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

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from . import _validate as v
from .errors import (
    ConstraintFunctionError,
    ConstraintFunctionTypeError,
    InvalidInputError,
    InvalidTypeError,
    QPFormationError,
)

__all__ = [
    "CollisionConstraint",
    "Constraint",
    "ConvexConstraint",
    "ObstacleConstraint",
    "RangeConstraint",
    "Region",
    "ViewMargin",
    "region",
]

FloatArray = NDArray[np.float64]


class Region:
    """Names of the three regions of a constraint (paper Fig. 2)."""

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
    robot's own position) over every truth within ``ε`` of the view (``docs/design.md``
    §5, §15).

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

        The sampled filter's ``give`` (``docs/design.md`` §5): the constraint's target,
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
    """

    radius: float = 1.6
    critical_radius: float = 1.3

    def __post_init__(self) -> None:
        super().__post_init__()
        r, rc = self.radius, self.critical_radius
        if type(r) is float and type(rc) is float and 0.0 < rc < r < math.inf:
            return                                      # the common case, checked fast
        r = v.real(self.radius, f"constraint {self.label}: radius", positive=True)
        rc = v.real(self.critical_radius, f"constraint {self.label}: critical_radius",
                    positive=True)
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
        so no gradient term is needed (``docs/design.md`` §5).
        """
        return ViewMargin(float(2.0 * self.radius * eps - eps * eps))

    def give_margin(self, give: float) -> float:
        """``2r·give − give²`` [m²]: the keeper (the target) holds radius ``r − give``.

        Its source may then be up to ``give`` farther from it than the keeper allows
        itself, and the keeper, not the source, closes the distance (``docs/design.md`` §5).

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


@v.checked_arguments
@dataclass(frozen=True, init=False)
class ObstacleConstraint(Constraint):
    """A disk obstacle kept out by one robot: ``g = r² − ‖q − c‖²``.

    A constraint of one robot: its edge has ``source == target == robot`` (the
    obstacle, a fixed part of the world, is the source) and ``∂g/∂q_source = 0``.
    ``g`` is concave (``∇²g = −2I``), outside the paper's convex framework; see
    ``docs/design.md`` for what its guarantees become.

    Parameters
    ----------
    robot : str
        The robot that keeps out of the obstacle.
    center : (x, y)
        The obstacle's center [m].
    radius : float
        Its radius ``r`` [m]; the constraint is violated inside it.
    critical_radius : float
        ``r_c > r`` [m]: the critical region begins within ``r_c`` of the center,
        ``δ = r² − r_c²`` [m²].

    Raises
    ------
    InvalidInputError
        A non-positive radius or ``critical_radius <= radius``, naming the robot.
    """

    center: tuple[float, float]
    radius: float
    critical_radius: float

    unary: ClassVar[bool] = True
    hard_start: ClassVar[bool] = True

    def __init__(self, robot: str, center: tuple[float, float], radius: float,
                 critical_radius: float) -> None:
        object.__setattr__(self, "source", robot)
        object.__setattr__(self, "target", robot)
        object.__setattr__(self, "center", center)
        object.__setattr__(self, "radius", radius)
        object.__setattr__(self, "critical_radius", critical_radius)
        self.__post_init__()

    def __post_init__(self) -> None:
        super().__post_init__()
        who = f"ObstacleConstraint of robot {self.source!r}"
        object.__setattr__(self, "center", v.point(self.center, f"{who}: center"))
        r = v.real(self.radius, f"{who}: radius", positive=True)
        rc = v.real(self.critical_radius, f"{who}: critical_radius", positive=True)
        if rc <= r:
            raise InvalidInputError(f"{who}: critical_radius ({rc}) must be larger than "
                                    f"radius ({r}): the critical region lies outside the "
                                    "obstacle")
        object.__setattr__(self, "radius", r)
        object.__setattr__(self, "critical_radius", rc)

    @property
    def robot(self) -> str:
        """The robot that keeps the constraint."""
        return self.target

    @property
    def label(self) -> str:
        """``'robot|obstacle(x, y)'``."""
        return f"{self.target}|obstacle({self.center[0]:g}, {self.center[1]:g})"

    @property
    def delta(self) -> float:
        """``δ = r² − r_c²`` [m²]."""
        return float(self.radius**2 - self.critical_radius**2)

    @property
    def curvature_bound(self) -> float:
        """``L = 0``: ``∇²g = −2I ⪯ 0`` (concave; the tangent plane bounds ``g`` above)."""
        return 0.0

    def view_margin(self, eps: float) -> ViewMargin:
        """0: the robot's own position is exact and the obstacle is fixed."""
        return ViewMargin(0.0)

    def evaluate(self, q_source: FloatArray, q_target: FloatArray
                 ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``g = r² − ‖q_t − c‖²``, ``∂g/∂q_t = −2(q_t − c)``, ``∂g/∂q_s = 0``."""
        return self.evaluate_many([self] * len(q_target), q_source, q_target)

    @classmethod
    def evaluate_many(cls, constraints: Sequence[Constraint], q_source: FloatArray,
                      q_target: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Vectorised over the stacked centers and radii."""
        obs = [k for k in constraints if isinstance(k, ObstacleConstraint)]
        c: FloatArray = np.array([k.center for k in obs], dtype=float).reshape(-1, 2)
        r2 = np.array([k.radius**2 for k in obs])
        d = np.asarray(q_target, dtype=float) - c
        return r2 - np.einsum("ij,ij->i", d, d), np.zeros_like(d), -2.0 * d

    def distance(self, q_source: FloatArray, q_target: FloatArray) -> FloatArray:
        """Distance [m] from the robot to the obstacle's center."""
        return np.asarray(np.linalg.norm(q_target - np.asarray(self.center), axis=-1))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        return {"type": type(self).__name__, "robot": self.target,
                "center": list(self.center), "radius": self.radius,
                "critical_radius": self.critical_radius}


@v.checked_arguments
@dataclass(frozen=True)
class CollisionConstraint(Constraint):
    """Two robots of the team keep apart: ``g = d² − ‖q_a − q_b‖²``.

    Shared by both robots: its edge is ``(source a, target b)``; the paper's laws
    (closed form, ``safety="paper"``) have the target keep it, like every edge, and
    ``safety="sampled"`` has both keep it. ``g`` is concave (``∇²g = −2I`` in either
    robot's position); see ``docs/design.md``.

    Parameters
    ----------
    source, target : str
        The robots ``a`` and ``b``.
    min_distance : float
        ``d`` [m]: the constraint is violated closer than ``d``.
    critical_distance : float
        ``d_c > d`` [m]: the critical region begins closer than ``d_c``,
        ``δ = d² − d_c²`` [m²].

    Raises
    ------
    InvalidInputError
        A non-positive distance or ``critical_distance <= min_distance``, naming the edge.
    """

    min_distance: float = 0.3
    critical_distance: float = 0.5

    hard_start: ClassVar[bool] = True

    def __post_init__(self) -> None:
        super().__post_init__()
        d = v.real(self.min_distance, f"constraint {self.label}: min_distance", positive=True)
        dc = v.real(self.critical_distance, f"constraint {self.label}: critical_distance",
                    positive=True)
        if dc <= d:
            raise InvalidInputError(
                f"constraint {self.label}: critical_distance ({dc}) must be larger than "
                f"min_distance ({d}): the critical region lies outside the collision disk")
        object.__setattr__(self, "min_distance", d)
        object.__setattr__(self, "critical_distance", dc)

    @property
    def delta(self) -> float:
        """``δ = d² − d_c²`` [m²]."""
        return float(self.min_distance**2 - self.critical_distance**2)

    @property
    def curvature_bound(self) -> float:
        """``L = 0``: ``∇²g = −2I ⪯ 0`` (concave; the tangent plane bounds ``g`` above)."""
        return 0.0

    def view_margin(self, eps: float) -> ViewMargin:
        """``m = 2ε‖ê‖`` [m²] with ``‖ê‖ = √(d² − ĝ)``, and ``‖∇g − ∇ĝ‖ ≤ 2ε`` [m].

        For a view ``ê`` of the separation within ``ε`` of the truth ``e``,
        ``g − ĝ = ‖ê‖² − ‖e‖² ≤ 2ε‖ê‖`` and ``∇g = ∓2e``, so the tangent-plane argument
        of ``docs/design.md`` §15 holds on the true positions.
        """
        return ViewMargin(0.0, 2.0 * eps, float(self.min_distance**2), 2.0 * eps)

    def evaluate(self, q_source: FloatArray, q_target: FloatArray
                 ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``g = d² − ‖e‖²``, ``∂g/∂q_t = −2e``, ``∂g/∂q_s = 2e``, ``e = q_t − q_s``."""
        return self.evaluate_many([self] * len(q_source), q_source, q_target)

    @classmethod
    def evaluate_many(cls, constraints: Sequence[Constraint], q_source: FloatArray,
                      q_target: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Vectorised over the stacked distances."""
        d2 = np.array([k.min_distance**2 for k in constraints])  # type: ignore[attr-defined]
        e = q_target - q_source
        return d2 - np.einsum("ij,ij->i", e, e), 2.0 * e, -2.0 * e

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        return {**super().to_dict(), "min_distance": self.min_distance,
                "critical_distance": self.critical_distance}


def range_evaluate(r2: FloatArray, q_source: FloatArray, q_target: FloatArray
                   ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Range constraints on stacked arrays: ``r2`` (k,) [m²], positions (k, 2) [m]."""
    d = q_target - q_source
    g = np.einsum("ij,ij->i", d, d) - r2
    grad_target = 2.0 * d
    return g, -grad_target, grad_target


#: Points at which :class:`ConvexConstraint` probes the joint Hessian of a ``g`` given
#: with a ``curvature`` (seeded with :data:`CURVATURE_SEED`).
CURVATURE_PROBES = 24
CURVATURE_SEED = 2003

GFunc = Callable[[FloatArray, FloatArray], float]
GradFunc = Callable[[FloatArray, FloatArray], Any]


@v.checked_arguments
@dataclass(frozen=True)
class ConvexConstraint(Constraint):
    """A user-defined convex constraint ``g(q_source, q_target) <= 0``.

    Parameters
    ----------
    source, target : str
        ``target`` keeps the constraint induced by ``source``.
    g : callable
        ``g(q_source, q_target) -> float``, positions of shape (2,) [m].
    grad_source, grad_target : callable
        ``∂g/∂q_source`` and ``∂g/∂q_target``, each returning a (2,) array.
    threshold : float
        ``δ < 0``: the constraint is active (critical) when ``g >= δ``.
    name : str, optional
        A label for figures and tables.
    curvature : float, optional
        ``L >= 0``: half a bound on the joint Hessian of ``g`` in both robots'
        positions, ``∇²g(q_s, q_t) ⪯ 2L·I`` (4×4) [constraint units / m²]. For a
        convex ``g`` a bound ``L`` of the Hessian in either robot's position alone is
        one (the largest eigenvalue of a positive semi-definite block matrix is at
        most the sum of its diagonal blocks'); for ``g`` of the separation
        ``q_t − q_s`` alone it is the bound of that function's Hessian, 2 for
        ``g = ‖q_s − q_t‖² − r²``. Needed only by
        ``QPSafetyFilter(safety="sampled")``, whose one-step theorem it is
        (``docs/design.md``, the sampled filter). Checked when the constraint is made:
        the joint Hessian is taken by central differences of ``grad_source`` and
        ``grad_target`` at :data:`CURVATURE_PROBES` seeded points around the origin
        (within 1, 10 and 100 m), and an ``L`` that some point disproves is refused,
        naming the point and the eigenvalue found. The probe can only disprove: a
        bound that holds at the probes may still fail elsewhere.

    Raises
    ------
    InvalidInputError
        A ``threshold`` that is not < 0, a negative ``curvature``, or a curvature the
        joint Hessian's probe disproves.
    """

    g: GFunc = field(default=None, repr=False)  # type: ignore[assignment]
    grad_source: GradFunc = field(default=None, repr=False)  # type: ignore[assignment]
    grad_target: GradFunc = field(default=None, repr=False)  # type: ignore[assignment]
    threshold: float = -0.1
    name: str = ""
    curvature: float | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        for fname in ("g", "grad_source", "grad_target"):
            if not callable(getattr(self, fname)):
                raise InvalidTypeError(
                    f"constraint {self.label}: {fname} must be a callable, "
                    f"got {getattr(self, fname)!r}")
        if not isinstance(self.name, str):
            raise InvalidTypeError(f"constraint {self.label}: name must be a str, "
                                   f"got {self.name!r}")
        d = v.real(self.threshold, f"constraint {self.label}: threshold")
        if not d < 0:
            raise InvalidInputError(
                f"constraint {self.label}: threshold δ must be < 0, got {d}")
        if self.curvature is not None:
            L = v.real(self.curvature, f"constraint {self.label}: curvature",
                       nonnegative=True)
            self._check_curvature(L)

    def _check_curvature(self, L: float) -> None:
        """Refuse ``curvature = L`` where the joint Hessian's probe finds an eigenvalue > 2L."""
        rng = np.random.default_rng(CURVATURE_SEED)
        points = np.concatenate([rng.normal(0.0, scale, size=(CURVATURE_PROBES // 3 + 1, 4))
                                 for scale in (1.0, 10.0, 100.0)])[:CURVATURE_PROBES]
        for x in points:
            H = self._joint_hessian(x)
            if H is None:
                continue
            top = float(np.linalg.eigvalsh(H)[-1])
            if top > 2.0 * L + 1e-4 * (1.0 + 2.0 * L + float(np.abs(H).max())):
                raise InvalidInputError(
                    f"constraint {self.label}: curvature={L} is not a bound of g: at "
                    f"q_source = {np.round(x[:2], 6).tolist()}, q_target = "
                    f"{np.round(x[2:], 6).tolist()} the Hessian of g in both robots' "
                    f"positions has the eigenvalue {top:.6g} > 2·curvature = {2 * L:g}; "
                    f"give curvature >= {top / 2:.6g} (half the largest eigenvalue of the "
                    "4×4 Hessian; for a convex g, the bound in either robot alone)")

    def _joint_hessian(self, x: FloatArray) -> FloatArray | None:
        """The 4×4 Hessian of ``g`` at ``x = (q_s, q_t)`` by central differences of the gradients.

        None where a gradient raises or is not finite near ``x`` (the probe skips it).
        """
        def grad(y: FloatArray) -> FloatArray:
            gs = np.asarray(self.grad_source(y[:2].copy(), y[2:].copy()), dtype=float)
            gt = np.asarray(self.grad_target(y[:2].copy(), y[2:].copy()), dtype=float)
            return np.concatenate([gs.reshape(2), gt.reshape(2)])

        H = np.empty((4, 4))
        h = 1e-4 * max(1.0, float(np.abs(x).max()))
        try:
            with np.errstate(all="ignore"):
                for k in range(4):
                    e = np.zeros(4)
                    e[k] = h
                    H[:, k] = (grad(x + e) - grad(x - e)) / (2.0 * h)
        except Exception:  # noqa: BLE001 - outside the user's domain: not probed
            return None
        if not np.isfinite(H).all():
            return None
        return 0.5 * (H + H.T)

    @property
    def curvature_bound(self) -> float | None:
        """The ``curvature`` given, or None."""
        return None if self.curvature is None else float(self.curvature)

    @property
    def delta(self) -> float:
        """The threshold ``δ``."""
        return float(self.threshold)

    def evaluate(self, q_source: FloatArray, q_target: FloatArray
                 ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Call the user's functions row by row, checking what they return.

        Raises
        ------
        ConstraintFunctionError
            A function raised (its exception is chained), or returned a value of the
            wrong shape or a non-finite one; the message names the edge, the function
            and the positions [m]. A value that is not numbers at all raises the
            :class:`ConstraintFunctionTypeError` subclass (also a ``TypeError``).
        """
        k = len(q_source)
        g = np.empty(k)
        gs = np.empty((k, 2))
        gt = np.empty((k, 2))
        for e in range(k):
            qs, qt = q_source[e], q_target[e]
            g[e] = self._call("g", qs, qt, ())[()]
            gs[e] = self._call("grad_source", qs, qt, (2,))
            gt[e] = self._call("grad_target", qs, qt, (2,))
        return g, gs, gt

    def _call(self, fname: str, qs: FloatArray, qt: FloatArray,
              shape: tuple[int, ...]) -> FloatArray:
        """``self.<fname>(qs, qt)`` as a finite float array of ``shape``, else a named error."""
        def where() -> str:
            return (f"constraint {self.label}: {fname}(q_source={qs.tolist()}, "
                    f"q_target={qt.tolist()})")
        what = "a number" if shape == () else "2 numbers (an array of shape (2,))"
        try:
            value = getattr(self, fname)(qs.copy(), qt.copy())
        except Exception as exc:
            raise ConstraintFunctionError(f"{where()} raised {type(exc).__name__}: {exc}",
                                          self.label, fname) from exc
        try:
            raw = np.asarray(value)
        except Exception:                # a ragged sequence, or an object numpy refuses
            raw = np.asarray(None)
        if raw.dtype.kind not in "iuf":
            raise ConstraintFunctionTypeError(
                f"{where()} returned {value!r}; it must return {what}", self.label, fname)
        arr = raw.astype(float)
        if arr.size != int(np.prod(shape)) or (shape == () and arr.ndim > 1):
            raise ConstraintFunctionError(
                f"{where()} returned shape {arr.shape}; it must return {what}",
                self.label, fname)
        arr = arr.reshape(shape)
        if not np.isfinite(arr).all():
            raise ConstraintFunctionError(
                f"{where()} returned {arr.tolist()}, which is not finite", self.label, fname)
        return arr

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description (the functions themselves are not serialised)."""
        return {**super().to_dict(), "threshold": self.threshold, "name": self.name,
                "curvature": self.curvature}
