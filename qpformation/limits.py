"""The resource budget: how large a run, a sensor or a result file may be.

Sizes are checked up front, before anything is allocated or looped over, against
the module-level limits below; a request over a limit is refused with a
:class:`~qpformation.errors.ResourceLimitError` that gives the size asked for and
the limit. The limits are read when a check runs, so a program that needs more
may raise them::

    import qpformation as qf
    qf.limits.MEMORY_BUDGET = 16 * 2**30        # 16 GiB

Attributes
----------
MEMORY_BUDGET : int
    Largest memory [bytes] one run's arrays (the result, a sensor's latency
    buffer) or one result file's arrays may take: 4 GiB.
MAX_STEPS : int
    Most control periods one run may have (``duration / dt``): 10⁷, about ten
    minutes of the fastest controller on one core.
MAX_SUBSTEPS : int
    Most low-level sub-steps of a non-holonomic model in one run
    (control periods × ``ceil(dt / substep)``), and in one call of its ``step``: 10⁷.
MAX_FAULTS : int
    Most faults a scenario generator (``random_faulted_tree``) draws for one
    scenario: 10⁵.
MAX_EXPERIMENT_BYTES : int
    Largest experiment file read: 16 MiB (the shipped ones are a few kB).
MAX_MAGNITUDE : float
    Largest magnitude of a length given to a constructor (a coordinate or a radius
    [m]): 1e100, so that squares and products of two stay finite.
MAX_METADATA_BYTES : int
    Largest metadata member of a result file read: 256 MiB (it is decoded as JSON,
    which takes a few times its size).
MAX_NESTING : int
    Deepest nesting of lists and tables in an experiment file or in a result file's
    metadata: 100 (the shipped files nest 4 deep).
MAX_INSTANCES : int
    Most scenario instances of one experiment (``sweep.instances``): 10⁶. A
    comparison writes one file per run and one ``runs.csv`` row per run; a million
    instances of one controller is about 2 GB of run files.

Notes
-----
A generated team (``random_tree``) is checked before it is built: its graphs take
:data:`TEAM_BYTES` per robot, on top of its run's result. A run's memory is
estimated as its result's arrays (:class:`~qpformation.SimResult`:
positions, commands, velocities, modes, α, constraint values, fault factors,
states, inputs, limits, times) plus :data:`INFO_BYTES` per robot and sample for the
controller's own facts; a sensor's latency buffer holds ``latency / dt + 2``
copies of the team's positions.
"""

from __future__ import annotations

import math
from typing import Any

from .errors import InvalidTypeError, ResourceLimitError

__all__ = ["INFO_BYTES", "MAX_EXPERIMENT_BYTES", "MAX_FAULTS", "MAX_INSTANCES", "MAX_MAGNITUDE",
           "MAX_METADATA_BYTES", "MAX_NESTING", "MAX_STEPS",
           "MAX_SUBSTEPS", "MEMORY_BUDGET", "TEAM_BYTES", "check_instances",
           "check_latency_buffer", "check_scenario", "check_substeps", "check_team",
           "format_bytes", "result_bytes", "substeps"]

MEMORY_BUDGET: int = 4 * 2**30
"""Largest memory [bytes] of one run's arrays or of one result file's arrays (4 GiB)."""

MAX_STEPS: int = 10**7
"""Most control periods of one run."""

MAX_SUBSTEPS: int = 10**7
"""Most sub-steps of a robot model's low-level loop in one run, and in one ``step`` call."""

MAX_INSTANCES: int = 10**6
"""Most scenario instances of one experiment (``sweep.instances``)."""

INFO_BYTES: int = 16
"""Allowance [bytes] per robot and sample for a controller's facts (``SimResult.info``)."""

TEAM_BYTES: int = 2048
"""Allowance [bytes] per robot for a team's graphs, constraints and names (about 1.2 kB
measured on ``random_tree``)."""

MAX_FAULTS: int = 10**5
"""Most faults a scenario generator draws for one scenario."""

MAX_EXPERIMENT_BYTES: int = 16 * 2**20
"""Largest experiment file [bytes] read (16 MiB; the shipped ones are a few kB)."""

MAX_MAGNITUDE: float = 1e100
"""Largest magnitude of a length given (a coordinate or a radius [m]): the square or
product of two stays finite in float64 (below 1.8e308)."""

MAX_METADATA_BYTES: int = 256 * 2**20
"""Largest metadata member [bytes] of a result file read (256 MiB; decoding it takes a
few times that; a 10,000-robot run's is a few MB)."""

MAX_NESTING: int = 100
"""Deepest nesting of lists and tables read from an experiment file or a result file's
metadata (the shipped ones nest 4 deep)."""


def format_bytes(n: float) -> str:
    """``n`` bytes in the largest binary unit that keeps it >= 1 (``'894 GiB'``).

    Examples
    --------
    >>> from qpformation.limits import format_bytes
    >>> format_bytes(512), format_bytes(3 * 1024 ** 3)
    ('512 B', '3 GiB')
    """
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.4g} {unit}"
        n /= 1024
    return f"{n:.4g} PiB"  # pragma: no cover


def result_bytes(samples: int, n: int, m: int, states: int = 2, inputs: int = 2) -> int:
    """Estimated memory [bytes] of a run's result.

    Parameters
    ----------
    samples : int
        ``T``, control periods + 1.
    n, m : int
        Robots and constraint edges.
    states, inputs : int
        The robot model's state and input columns.

    Examples
    --------
    >>> from qpformation.limits import format_bytes, result_bytes
    >>> format_bytes(result_bytes(samples=901, n=1000, m=999))      # a 45 s run of 1,000 robots
    '104.8 MiB'
    """
    per_robot = 8 * (2 * 3 + 1 + 1 + states + inputs) + 1 + 1 + INFO_BYTES
    return int(samples) * (16 + n * per_robot + 8 * m)


def _over(what: str, size: str, limit: str, name: str, fix: str) -> ResourceLimitError:
    return ResourceLimitError(f"{what} needs {size}, over the limit of {limit} "
                              f"(qpformation.limits.{name}); {fix}")


def check_scenario(scenario: Any) -> None:
    """Refuse a scenario whose run would exceed the budget (steps, sub-steps or memory).

    Raises
    ------
    ResourceLimitError
        Naming the fields, the size asked for and the limit.

    Examples
    --------
    >>> import qpformation as qf
    >>> from qpformation.limits import check_scenario
    >>> check_scenario(qf.scenarios.paper_line())
    """
    if not (all(hasattr(scenario, a) for a in ("dt", "duration", "network", "robot"))
            and hasattr(type(scenario), "steps")):
        raise InvalidTypeError(f"check_scenario() takes a Scenario, got "
                               f"{type(scenario).__name__}")
    dt, duration = scenario.dt, scenario.duration
    ratio = duration / dt
    net = scenario.network
    robot = scenario.robot
    timing = f"Scenario duration / dt = {duration:g} s / {dt:g} s"
    if not ratio <= MAX_STEPS + 0.5:                    # also when it overflows to inf
        raise _over(timing, f"{ratio:.4g} control steps", f"{MAX_STEPS:.4g} steps",
                    "MAX_STEPS", "use a larger dt or a shorter duration")
    steps = scenario.steps
    need = result_bytes(steps + 1, net.n, net.m, len(robot.state_names),
                        len(robot.input_names))
    if need > MEMORY_BUDGET:
        raise _over(f"{timing} ({steps} steps) of {net.n} robots and {net.m} constraint edges",
                    f"about {format_bytes(need)} of results", format_bytes(MEMORY_BUDGET),
                    "MEMORY_BUDGET", "use a larger dt or a shorter duration")
    substep = getattr(robot, "substep", None)
    if isinstance(substep, (int, float)) and substep > 0:
        per = substeps(dt, float(substep))
        if steps * per > MAX_SUBSTEPS:
            raise _over(f"{type(robot).__name__}.substep = {substep:g} s with dt = {dt:g} s "
                        f"and {steps} control steps", f"{steps * per:.4g} model sub-steps",
                        f"{MAX_SUBSTEPS:.4g}", "MAX_SUBSTEPS",
                        "use a larger substep (0.01 s is a 100 Hz loop)")
    latency = getattr(scenario.sensing, "latency", None)
    if isinstance(latency, (int, float)) and latency > 0:
        check_latency_buffer(float(latency), dt, net.n, f"{type(scenario.sensing).__name__}")


def substeps(dt: float, substep: float) -> int:
    """Sub-steps of a model's low-level loop in one control period ``dt`` [s].

    Examples
    --------
    >>> from qpformation.limits import substeps
    >>> substeps(dt=0.05, substep=0.01)
    5
    """
    return max(1, math.ceil(dt / substep - 1e-9))


def check_substeps(model: Any, dt: float, substep: float) -> int:
    """Sub-steps of one ``step`` call, refused above :data:`MAX_SUBSTEPS`.

    Raises
    ------
    ResourceLimitError
        Naming the model's ``substep`` and ``dt`` [s].

    Examples
    --------
    >>> import qpformation as qf
    >>> from qpformation.limits import check_substeps
    >>> check_substeps(qf.Unicycle(), dt=0.05, substep=0.01)
    5
    """
    per = substeps(dt, substep)
    if per > MAX_SUBSTEPS:
        raise _over(f"{type(model).__name__}.substep = {substep:g} s with dt = {dt:g} s",
                    f"{per:.4g} sub-steps per step", f"{MAX_SUBSTEPS:.4g}", "MAX_SUBSTEPS",
                    "use a larger substep")
    return per


def check_latency_buffer(latency: float, dt: float, n: int, owner: str = "Sensing") -> None:
    """Refuse a latency whose buffer of past positions exceeds :data:`MEMORY_BUDGET`.

    Parameters
    ----------
    latency : float
        Age of neighbour information [s].
    dt : float
        Control period [s].
    n : int
        Robots.
    owner : str
        Name of the sensing model, for the message.

    Raises
    ------
    ResourceLimitError
        Naming ``latency``, the buffer's size and the budget.

    Examples
    --------
    >>> from qpformation.limits import check_latency_buffer
    >>> check_latency_buffer(latency=0.1, dt=0.05, n=30)
    """
    frames = math.floor(round(latency / dt, 9)) + 2
    need = frames * n * 2 * 8
    if need > MEMORY_BUDGET:
        raise _over(f"{owner}.latency = {latency:g} s at dt = {dt:g} s (a buffer of "
                    f"{frames:.4g} samples of {n} robots' positions)", format_bytes(need),
                    format_bytes(MEMORY_BUDGET), "MEMORY_BUDGET",
                    "use a shorter latency or a larger dt")


def check_instances(instances: float) -> None:
    """Refuse more scenario instances than :data:`MAX_INSTANCES`.

    Parameters
    ----------
    instances : float
        The number asked for (an int, or the float a file gave).

    Raises
    ------
    ResourceLimitError
        Giving the number and the limit.

    Examples
    --------
    >>> from qpformation.limits import check_instances
    >>> check_instances(500)                          # within the limit: nothing to say
    """
    if instances > MAX_INSTANCES:
        shown = f"{instances:,}" if isinstance(instances, int) else f"{instances:,.0f}"
        raise ResourceLimitError(
            f"{shown} scenario instances are over the limit of {MAX_INSTANCES:,} "
            "(qpformation.limits.MAX_INSTANCES); split the sweep into experiments with other "
            "seeds, or raise the limit")


def check_team(what: str, n: int, m: int, duration: Any = None, dt: Any = None) -> None:
    """Refuse a generated team too large for :data:`MEMORY_BUDGET`, before it is built.

    Parameters
    ----------
    what : str
        The generator, for the message (``"random_tree"``).
    n, m : int
        Robots and constraint edges it would build.
    duration, dt : float, optional
        The run's length and control period [s]; its result counts as well when both
        are numbers within :data:`MAX_STEPS` (else one step: the scenario checks them).

    Raises
    ------
    ResourceLimitError
        Giving the team size, the memory it needs and the budget.

    Examples
    --------
    >>> from qpformation.limits import check_team
    >>> check_team("random_tree", n=100, m=99, duration=60.0, dt=0.05)
    """
    try:
        ratio = float(duration) / float(dt)
    except (TypeError, ValueError, ZeroDivisionError, OverflowError):
        ratio = 1.0
    steps = max(1, int(ratio)) if ratio <= MAX_STEPS else 1  # else the scenario says so
    need = n * TEAM_BYTES + result_bytes(steps + 1, n, m)
    if need > MEMORY_BUDGET:
        raise _over(f"{what}: n = {n} robots ({m} constraint edges, {steps} steps)",
                    f"about {format_bytes(need)} for its graphs and result",
                    format_bytes(MEMORY_BUDGET), "MEMORY_BUDGET",
                    "use fewer robots or a shorter run")
