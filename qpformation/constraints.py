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
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import _validate as v
from .errors import InvalidInputError, InvalidTypeError

__all__ = [
    "Constraint",
    "ConvexConstraint",
    "RangeConstraint",
    "Region",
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
    """
    if g >= 0:
        return Region.UNSAFE
    if g >= delta:
        return Region.CRITICAL
    return Region.SAFE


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

    def __post_init__(self) -> None:
        v.name(self.source, f"{type(self).__name__}.source")
        v.name(self.target, f"{type(self).__name__}.target")
        if self.source == self.target:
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
        """``L``: a bound on the Hessian of ``g`` w.r.t. either robot's position, ``∇²g ⪯ L·I``.

        In constraint units per m² (None: unknown). The sampled-time QP filter
        (``QPSafetyFilter(safety="sampled")``) needs it to bound the second-order term
        of ``g`` over one step.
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
        """
        k = len(constraints)
        g = np.empty(k)
        gs = np.empty((k, 2))
        gt = np.empty((k, 2))
        for e, c in enumerate(constraints):
            ge, gse, gte = c.evaluate(q_source[e:e + 1], q_target[e:e + 1])
            g[e], gs[e], gt[e] = ge[0], gse[0], gte[0]
        return g, gs, gt

    def distance(self, q_source: FloatArray, q_target: FloatArray) -> FloatArray:
        """Euclidean distance [m] between source and target (for metrics)."""
        return np.asarray(np.linalg.norm(q_target - q_source, axis=-1))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description (for results and experiment files)."""
        return {"type": type(self).__name__, "source": self.source, "target": self.target}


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
        """``L = 2`` [dimensionless]: ``∇²g = 2I`` w.r.t. either robot's position."""
        return 2.0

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


GFunc = Callable[[FloatArray, FloatArray], float]
GradFunc = Callable[[FloatArray, FloatArray], Any]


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
        ``L >= 0``: a bound on the Hessian of ``g`` with respect to either robot's
        position, ``∇²g ⪯ L·I`` [constraint units / m²]. Needed only by
        ``QPSafetyFilter(safety="sampled")``; for ``g = ‖q_s − q_t‖² − r²`` it is 2.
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
        d = v.real(self.threshold, f"constraint {self.label}: threshold")
        if not d < 0:
            raise InvalidInputError(
                f"constraint {self.label}: threshold δ must be < 0, got {d}")
        if self.curvature is not None:
            v.real(self.curvature, f"constraint {self.label}: curvature", nonnegative=True)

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
        """Call the user's functions row by row."""
        k = len(q_source)
        g = np.empty(k)
        gs = np.empty((k, 2))
        gt = np.empty((k, 2))
        for e in range(k):
            val = float(self.g(q_source[e], q_target[e]))
            if not math.isfinite(val):
                raise InvalidInputError(f"constraint {self.label}: g returned {val}")
            g[e] = val
            gs[e] = np.asarray(self.grad_source(q_source[e], q_target[e]), dtype=float)
            gt[e] = np.asarray(self.grad_target(q_source[e], q_target[e]), dtype=float)
        return g, gs, gt

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description (the functions themselves are not serialised)."""
        return {**super().to_dict(), "threshold": self.threshold, "name": self.name,
                "curvature": self.curvature}
