"""Robot models that turn a commanded reference-point velocity into motion.

Every model follows the :class:`RobotModel` protocol: its state is an array with
one row per robot whose first two columns are the reference point ``(x, y)`` [m]
on which potentials and constraints are evaluated (``docs/design.md``, *Cars that
steer*).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import InvalidInputError

__all__ = ["Kinematics", "ModelStep", "RobotModel", "SingleIntegrator", "kinematics_of",
           "saturate"]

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


@dataclass(frozen=True)
class Kinematics:
    """How a robot model's reference point moves within one control period.

    What the sampled filter needs to bound a robot's motion between two samples
    (``docs/design.md``, *Robots that turn*); a model gives it as its ``kinematics``
    attribute (:func:`kinematics_of`).

    Attributes
    ----------
    max_speed : float
        Speed limit of the reference point [m/s].
    reference_distance : float
        ``l`` [m], how far ahead of the axle the reference point is; ``inf`` for a
        holonomic robot, whose reference point moves as commanded.
    substep : float
        Period of the robot's own low-level loop [s], which re-evaluates the
        feedback linearisation and holds its inputs in between; 0 for a robot that
        moves at the commanded velocity itself.
    max_turn_rate : float
        Limit of the turn rate [rad/s] (``inf``: none).
    cone : float
        ``c = l tan δ_max / L`` [dimensionless]: the reference point can move only
        within ``|u·e2| ≤ c|u·e1|`` of its heading ``e1`` (a car's steering limit);
        ``inf`` for a robot that can move in any direction.

    Examples
    --------
    >>> import qpformation as qf
    >>> kin = qf.CarLike(max_speed=0.2).kinematics
    >>> kin.max_speed
    0.2
    """

    max_speed: float
    reference_distance: float = math.inf
    substep: float = 0.0
    max_turn_rate: float = math.inf
    cone: float = math.inf

    @property
    def holonomic(self) -> bool:
        """Whether the reference point moves exactly as commanded (a point robot)."""
        return self.substep == 0.0 and math.isinf(self.reference_distance)

    @property
    def steers(self) -> bool:
        """Whether the commands it can realise are limited to a cone (a car)."""
        return math.isfinite(self.cone)


def kinematics_of(model: Any) -> Kinematics | None:
    """``model.kinematics`` if the model gives one, else None (a user's own model)."""
    kin = getattr(model, "kinematics", None)
    return kin if isinstance(kin, Kinematics) else None


@runtime_checkable
class RobotModel(Protocol):
    """A robot model driven through its reference point.

    Examples
    --------
    >>> import qpformation as qf
    >>> from qpformation.model import RobotModel
    >>> isinstance(qf.Unicycle(), RobotModel), qf.Unicycle().state_names
    (True, ('x', 'y', 'theta'))
    """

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


def saturate(u: FloatArray, max_speed: float | FloatArray
             ) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Scale each row of ``u`` down to norm ``max_speed`` [m/s], keeping its direction.

    Overflow-safe: a row whose squared norm overflows float64 (components above
    about 1.3e154) is divided by its largest component before its norm is taken,
    and a row with infinite components points along their signs, so any command
    that is not NaN becomes a finite velocity in its own direction.

    Parameters
    ----------
    u : ndarray (n, 2)
        Commanded velocities [m/s].
    max_speed : float or ndarray (n,)
        Speed limit [m/s], one for every row or one per row (a mixed team).

    Returns
    -------
    velocity : ndarray (n, 2)
        The saturated velocities [m/s] (NaN rows stay NaN).
    limited : ndarray of bool (n,)
        Whether the row was scaled down.
    """
    if np.ndim(max_speed):
        max_speed = np.asarray(max_speed, dtype=float)
        if not (max_speed > 0).all():
            raise InvalidInputError(f"saturate: every max_speed must be > 0 [m/s], got "
                                    f"{max_speed[~(max_speed > 0)][:3].tolist()}")
    elif not max_speed > 0:
        raise InvalidInputError(f"saturate: max_speed must be > 0 [m/s], got {max_speed}")
    u = np.asarray(u, dtype=float)
    speed = np.sqrt(np.einsum("ij,ij->i", u, u))        # inf where ‖u‖² overflows
    limited: NDArray[np.bool_] = np.asarray(speed > max_speed)
    scale = np.where(limited, max_speed / np.where(limited, speed, 1.0), 1.0)
    huge = np.isinf(speed)
    if not huge.any():
        return u * scale[:, None], limited
    with np.errstate(invalid="ignore"):
        out = u * scale[:, None]                         # rows with huge speed: redone below
        uh = u[huge]
        top = np.abs(uh).max(axis=1)
        w = uh / top[:, None]                            # components in [-1, 1]
    w = np.where(np.isinf(uh), np.sign(uh), np.where(np.isinf(top)[:, None], 0.0, w))
    top_speed = np.asarray(max_speed)[huge] if np.ndim(max_speed) else max_speed
    out[huge] = w * (top_speed / np.hypot(w[:, 0], w[:, 1]))[:, None]
    return out, limited


@v.checked_arguments
@dataclass(frozen=True)
class SingleIntegrator:
    """The holonomic point robot ``q̇ = u`` of Assumption 2, speed-limited by norm.

    Parameters
    ----------
    max_speed : float
        The paper's ``q̇_max`` [m/s]; a faster command is scaled down, its
        direction kept.

    Examples
    --------
    >>> import qpformation as qf
    >>> robot = qf.SingleIntegrator(max_speed=0.3)
    >>> scenario = qf.scenarios.paper_line(robot=robot, duration=1.0)
    >>> float(scenario.network.max_speed)
    0.3
    """

    max_speed: float = 0.2
    state_names: ClassVar[tuple[str, ...]] = ("x", "y")
    input_names: ClassVar[tuple[str, ...]] = ("vx", "vy")

    def __post_init__(self) -> None:
        v.real(self.max_speed, "SingleIntegrator.max_speed", positive=True)

    @property
    def kinematics(self) -> Kinematics:
        """It moves at the commanded velocity: a holonomic point of speed ``max_speed``."""
        return Kinematics(self.max_speed)

    def initial_state(self, positions: FloatArray, headings: FloatArray | None = None
                      ) -> FloatArray:
        """The state is the position itself."""
        return np.array(positions, dtype=float)

    def step(self, state: FloatArray, u: FloatArray, dt: float,
             speed_factor: FloatArray) -> ModelStep:
        """Exact integration of the held, saturated command: ``q ← q + dt·sat(u)·factor``."""
        u = checked_commands(self, state, u, dt)
        vel, limited = saturate(u, self.max_speed)
        vel = vel * speed_factor[:, None]
        return ModelStep(state + dt * vel, vel, vel, limited)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        return {"type": "SingleIntegrator", "max_speed": self.max_speed}


def checked_commands(model: Any, state: FloatArray, u: FloatArray, dt: float) -> FloatArray:
    """``u`` as a float array (n, 2) for ``state`` (n, s), and ``dt`` > 0, else a named error."""
    u = np.asarray(u, dtype=float)
    n = len(state)
    if u.shape != (n, 2):
        raise InvalidInputError(f"{type(model).__name__}.step: the commands must have shape "
                                f"({n}, 2), one row per robot of the state, got {u.shape}")
    if not dt > 0:
        raise InvalidInputError(f"{type(model).__name__}.step: dt must be > 0 [s], got {dt}")
    return u


def same_length(function: str, **arrays: Any) -> tuple[FloatArray, ...]:
    """The arrays as float arrays of one shape (n,), else a named error."""
    out = tuple(np.asarray(a, dtype=float) for a in arrays.values())
    shapes = {k: a.shape for k, a in zip(arrays, out)}
    if any(len(s) != 1 for s in shapes.values()) or len(set(shapes.values())) != 1:
        raise InvalidInputError(f"{function}: {', '.join(arrays)} must be 1-d arrays of one "
                                f"length (one value per robot), got shapes {shapes}")
    return out


