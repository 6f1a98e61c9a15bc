"""A user's own constraint: g and its gradients as callables, with a probed curvature bound."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import (
    ConstraintFunctionError,
    ConstraintFunctionTypeError,
    InvalidInputError,
    InvalidTypeError,
)
from .constraints import Constraint

__all__ = ["ConvexConstraint"]


FloatArray = NDArray[np.float64]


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
        (``docs/design.md``, *The sampled-time filter*). Checked when the constraint is made:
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

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> corridor = qf.ConvexConstraint(
    ...     "R1", "R2", g=lambda qs, qt: qt[0] ** 2 - 1.0,
    ...     grad_source=lambda qs, qt: np.zeros(2),
    ...     grad_target=lambda qs, qt: np.array([2.0 * qt[0], 0.0]),
    ...     threshold=-0.36, curvature=2.0, name="corridor")
    >>> g, _, grad_target = corridor.evaluate(np.zeros((1, 2)), np.array([[0.5, 3.0]]))
    >>> g.tolist(), grad_target.tolist()
    ([-0.75], [[1.0, 0.0]])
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
        who = (f"constraint {self.label}: {fname}(q_source={qs.tolist()}, "
               f"q_target={qt.tolist()})")
        label = self.label
        return v.user_call(getattr(self, fname), who, (qs.copy(), qt.copy()), shape,
                           error=lambda m: ConstraintFunctionError(m, label, fname),
                           type_error=lambda m: ConstraintFunctionTypeError(m, label, fname))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description (the functions themselves are not serialised)."""
        return {**super().to_dict(), "threshold": self.threshold, "name": self.name,
                "curvature": self.curvature}
