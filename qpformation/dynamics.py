"""Robot models that turn a commanded reference-point velocity into motion.

Every model follows the :class:`RobotModel` protocol: its state is an array with
one row per robot whose first two columns are the reference point ``(x, y)`` [m]
on which potentials and constraints are evaluated (DESIGN §5).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from . import _validate as v

__all__ = ["ModelStep", "RobotModel", "SingleIntegrator", "saturate"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ModelStep:
    """What a robot model did over one control period.

    Attributes
    ----------
    state : ndarray (n, s)
        The state at the end of the period.
    velocity : ndarray (n, 2)
        Reference-point velocity actually applied [m/s] (mean over the period).
    inputs : ndarray (n, k)
        The model's own inputs (``k`` = ``len(input_names)``).
    limited : ndarray of bool (n,)
        Whether a limit of the model bound for that robot.
    """

    state: FloatArray
    velocity: FloatArray
    inputs: FloatArray
    limited: NDArray[np.bool_]


@runtime_checkable
class RobotModel(Protocol):
    """A robot model driven through its reference point."""

    @property
    def max_speed(self) -> float:
        """Speed limit of the reference point [m/s]."""
        ...

    @property
    def state_names(self) -> tuple[str, ...]:
        """Names of the state columns (the first two are ``x``, ``y``)."""
        ...

    @property
    def input_names(self) -> tuple[str, ...]:
        """Names of the model's own inputs."""
        ...

    def initial_state(self, positions: FloatArray, headings: FloatArray | None) -> FloatArray:
        """The state (n, s) from reference-point positions [m] and headings [rad]."""
        ...

    def step(self, state: FloatArray, u: FloatArray, dt: float,
             speed_factor: FloatArray) -> ModelStep:
        """Advance by ``dt`` [s] under commanded reference velocity ``u`` (n, 2) [m/s]."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        ...


def saturate(u: FloatArray, max_speed: float) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Scale each row of ``u`` down to norm ``max_speed`` [m/s], keeping its direction."""
    speed = np.sqrt(np.einsum("ij,ij->i", u, u))
    limited = speed > max_speed
    scale = np.where(limited, max_speed / np.where(limited, speed, 1.0), 1.0)
    return u * scale[:, None], limited


@dataclass(frozen=True)
class SingleIntegrator:
    """The holonomic point robot ``q̇ = u`` of Assumption 2, speed-limited by norm.

    Parameters
    ----------
    max_speed : float
        The paper's ``q̇_max`` [m/s]; a faster command is scaled down, its
        direction kept.
    """

    max_speed: float = 0.2
    state_names: tuple[str, ...] = ("x", "y")
    input_names: tuple[str, ...] = ("vx", "vy")

    def __post_init__(self) -> None:
        v.real(self.max_speed, "SingleIntegrator.max_speed", positive=True)

    def initial_state(self, positions: FloatArray, headings: FloatArray | None = None
                      ) -> FloatArray:
        """The state is the position itself."""
        return np.array(positions, dtype=float)

    def step(self, state: FloatArray, u: FloatArray, dt: float,
             speed_factor: FloatArray) -> ModelStep:
        """Exact integration of the held, saturated command: ``q ← q + dt·sat(u)·factor``."""
        vel, limited = saturate(u, self.max_speed)
        vel = vel * speed_factor[:, None]
        return ModelStep(state + dt * vel, vel, vel, limited)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        return {"type": "SingleIntegrator", "max_speed": self.max_speed}
