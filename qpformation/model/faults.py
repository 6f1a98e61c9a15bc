"""Faults the simulator injects: a robot that stops, slows down, fails or goes blind.

A fault is active on ``start <= t < start + duration``. Every fault is a frozen
dataclass with a :meth:`Fault.speed_factor` (1 = unaffected); faults that also
touch what a robot senses or sends hook into :mod:`qpformation.sensing`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .. import _validate as v
from ..errors import InvalidInputError

__all__ = ["Fail", "Fault", "SensorDropout", "Slow", "Stop", "first_sample", "touches_sensing"]


def first_sample(t: float, dt: float) -> float:
    """The index of the first control sample at or after time ``t`` [s].

    The simulator's samples are ``t_k = k·dt`` computed as ``float(k) * dt`` (what
    ``np.arange(T) * dt`` gives), and this is the smallest ``k >= 0`` with
    ``float(k) * dt >= t`` in that same arithmetic, so a fault that starts at ``t``
    acts from sample ``k`` on in the simulator, in the sensors and in every fault
    kind alike (``inf`` for ``t = inf``). With ``dt = 0.03`` and ``t = 0.33`` it is 12:
    ``11 * 0.03`` is ``0.32999999999999996``.

    Parameters
    ----------
    t : float
        A time [s] (``>= 0`` or ``inf``).
    dt : float
        The control period [s], ``> 0``.
    """
    ratio = t / dt
    if math.isinf(ratio):
        return math.inf
    k = max(0, math.ceil(ratio))
    while k > 0 and (k - 1) * dt >= t:
        k -= 1
    while k * dt < t:
        k += 1
    return k


@v.checked_arguments
@dataclass(frozen=True)
class Fault:
    """Base of the faults: ``robot`` is affected on ``[start, start + duration)``.

    Parameters
    ----------
    robot : str
        The affected robot.
    start : float
        When the fault begins [s].
    duration : float
        How long it lasts [s]; ``inf`` for good.

    Examples
    --------
    >>> import qpformation as qf
    >>> fault = qf.Stop("R3", start=15.0, duration=7.0)
    >>> isinstance(fault, qf.Fault), fault.end
    (True, 22.0)
    """

    robot: str
    start: float = 0.0
    duration: float = math.inf

    def __post_init__(self) -> None:
        kind = type(self).__name__
        v.name(self.robot, f"{kind}.robot")
        v.real(self.start, f"{kind}({self.robot!r}).start", nonnegative=True)
        d = v.real(self.duration, f"{kind}({self.robot!r}).duration", allow_inf=True)
        if not d > 0:
            raise InvalidInputError(f"{kind}({self.robot!r}).duration must be > 0, got {d}")

    @property
    def end(self) -> float:
        """``start + duration`` [s]."""
        return self.start + self.duration

    def active(self, t: float) -> bool:
        """Whether the fault acts at time ``t`` [s]."""
        return self.start <= t < self.end

    def speed_factor(self) -> float:
        """Multiplier in ``[0, 1]`` of the robot's applied velocity while active (1 = none).

        The simulator refuses a factor outside ``[0, 1]`` (or NaN) with an
        :class:`~qpformation.InvalidInputError` naming the fault and the time: the
        sampled-time guarantee holds for robots that move along their command at most
        as far as commanded.
        """
        return 1.0

    def silent(self, t: float) -> bool:
        """Whether the robot sends nothing at ``t`` [s] (its observers hold its last message)."""
        return False

    def blind(self, t: float) -> bool:
        """Whether the robot's own observations of the others are frozen at time ``t`` [s]."""
        return False

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description (``end`` is ``None`` for a fault for good)."""
        return {"type": type(self).__name__, "robot": self.robot, "start": self.start,
                "duration": None if math.isinf(self.duration) else self.duration}


@v.checked_arguments
@dataclass(frozen=True)
class Stop(Fault):
    """The robot does not move while active (``duration=inf``: failed for good).

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(stop_robot=None, duration=2.0,
    ...                                    faults=[qf.Stop("R3", start=0.0, duration=1.0)])
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> bool((result.positions[20, 2] == result.positions[0, 2]).all())   # still for 1 s
    True
    """

    def speed_factor(self) -> float:
        """0: the robot stands still."""
        return 0.0


@v.checked_arguments
@dataclass(frozen=True)
class Slow(Fault):
    """The robot moves at ``factor`` times its commanded speed while active.

    Parameters
    ----------
    factor : float
        Speed multiplier in ``[0, 1]``.

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(stop_robot=None, duration=1.0,
    ...                                    faults=[qf.Slow("R3", start=0.0, factor=0.5)])
    >>> qf.simulate(scenario, qf.ClosedFormSwitching()).positions.shape
    (21, 3, 2)
    """

    factor: float = 0.5

    def __post_init__(self) -> None:
        super().__post_init__()
        f = v.real(self.factor, f"Slow({self.robot!r}).factor", nonnegative=True)
        if f > 1:
            raise InvalidInputError(f"Slow({self.robot!r}).factor must be in [0, 1], got {f}")

    def speed_factor(self) -> float:
        """``factor``."""
        return float(self.factor)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        return {**super().to_dict(), "factor": self.factor}


@v.checked_arguments
@dataclass(frozen=True, init=False)
class Fail(Fault):
    """The robot fails for good at ``at``: it stops and stops talking.

    From ``at`` on it does not move (speed factor 0) and sends nothing: every robot
    that observes it (its followers, the targets of the constraints it induces)
    holds the last message it received from it (:mod:`qpformation.sensing`). In the
    sampled simulation the robot stops at the first control sample at or after
    ``at`` (:func:`first_sample`, one computation for the simulator and the sensors);
    the message of that sample, which carries the position it stays at, is its last,
    so with perfect sensing its neighbours' views of it stay exact.

    Parameters
    ----------
    robot : str
        The robot that fails.
    at : float
        When it fails [s].
    start : float, optional
        Another name of ``at`` [s].
    duration : float
        Only ``inf`` (the default) [s]: a failure is for good.

    Raises
    ------
    InvalidInputError
        A finite ``duration`` (a temporary stop is :class:`Stop`), or a bad ``at``.

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(stop_robot=None, faults=[qf.Fail("R3", at=1.0)],
    ...                                    duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> bool((result.positions[-1, 2] == result.positions[20, 2]).all())   # still from 1 s
    True
    """

    def __init__(self, robot: str, at: float = 0.0, *, start: float | None = None,
                 duration: float = math.inf) -> None:
        v.name(robot, "Fail.robot")
        if start is not None:
            at = start
        d = v.real(duration, f"Fail({robot!r}).duration", allow_inf=True)
        if not math.isinf(d):
            raise InvalidInputError(
                f"Fail({robot!r}).duration must be inf: a failure is for good, got {d}; "
                f"for a robot that stops for {d} s and resumes use Stop({robot!r}, "
                f"start={at!r}, duration={d})")
        at = v.real(at, f"Fail({robot!r}).at", nonnegative=True)
        object.__setattr__(self, "robot", robot)
        object.__setattr__(self, "start", at)
        object.__setattr__(self, "duration", math.inf)
        self.__post_init__()

    def __repr__(self) -> str:
        return f"Fail(robot={self.robot!r}, at={self.start!r})"

    @property
    def at(self) -> float:
        """When the robot fails [s] (``start``)."""
        return float(self.start)

    def speed_factor(self) -> float:
        """0: the robot stands still."""
        return 0.0

    def silent(self, t: float) -> bool:
        """From ``at`` on the robot sends nothing."""
        return t >= self.start

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        return {**super().to_dict(), "at": self.start}


@v.checked_arguments
@dataclass(frozen=True)
class SensorDropout(Fault):
    """The robot's own sensing of the others drops out on ``[start, start + duration)``.

    While active, every view the robot has of another robot (its leader, the sources
    of the constraints that target it) is frozen at its last value before the
    dropout; it still moves and the others still see it.

    Parameters
    ----------
    robot : str
        The robot whose sensors drop out.
    start : float
        When the dropout begins [s].
    duration : float
        How long it lasts [s].

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(stop_robot=None, duration=2.0,
    ...                                    faults=[qf.SensorDropout("R2", start=0.5,
    ...                                                             duration=1.0)])
    >>> qf.simulate(scenario, qf.ClosedFormSwitching()).positions.shape
    (41, 3, 2)
    """

    def blind(self, t: float) -> bool:
        """While active the robot's observations are frozen."""
        return self.active(t)


def touches_sensing(fault: Any) -> bool:
    """Whether a fault overrides :meth:`Fault.silent` or :meth:`Fault.blind` (acts on views)."""
    kind = type(fault)
    return (getattr(kind, "silent", Fault.silent) is not Fault.silent
            or getattr(kind, "blind", Fault.blind) is not Fault.blind)
