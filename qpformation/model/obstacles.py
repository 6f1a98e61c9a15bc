"""The concave constraints: a disk obstacle kept out by one robot, two robots kept apart."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import InvalidInputError
from .constraints import Constraint, ViewMargin

__all__ = ["CollisionConstraint", "ObstacleConstraint"]


FloatArray = NDArray[np.float64]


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

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> c = qf.ObstacleConstraint("R1", center=(0.0, 3.0), radius=0.5, critical_radius=0.8)
    >>> g, _, _ = c.evaluate(np.zeros((1, 2)), np.array([[0.0, 2.0]]))
    >>> g.tolist()                              # r² − ‖q − c‖² [m²]: outside
    [-0.75]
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
        r = v.real(self.radius, f"{who}: radius", positive=True, length=True)
        rc = v.real(self.critical_radius, f"{who}: critical_radius", positive=True,
                    length=True)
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

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> c = qf.CollisionConstraint("R2", "R3", min_distance=0.4, critical_distance=0.6)
    >>> g, _, _ = c.evaluate(np.array([[0.0, 0.0]]), np.array([[1.0, 0.0]]))
    >>> g.round(2).tolist(), round(c.delta, 2)      # 0.4² − 1² [m²]; δ = 0.4² − 0.6²
    ([-0.84], -0.2)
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
        of ``docs/design.md`` (*Worlds with obstacles*) holds on the true positions.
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
