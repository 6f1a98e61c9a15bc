"""One exception tree rooted at :class:`QPFormationError`, and the warnings.

Every error raised for bad input is a :class:`QPFormationError` and also a
:class:`ValueError` (or a :class:`TypeError` for a wrong type); its message names
the robot, edge or field at fault.
"""

from __future__ import annotations

__all__ = [
    "BackendNotAvailable",
    "ConditionOneError",
    "CriticalSetpointWarning",
    "ExperimentError",
    "GraphError",
    "InfeasibleQP",
    "InvalidInputError",
    "InvalidTypeError",
    "MissingExtraError",
    "OutputFolderError",
    "QPFormationError",
    "QPFormationWarning",
    "SolverError",
    "UnsafeStartWarning",
]


class QPFormationError(Exception):
    """Root of every error this library raises."""


class InvalidInputError(QPFormationError, ValueError):
    """A value given by the user is out of range, inconsistent or unknown."""


class InvalidTypeError(QPFormationError, TypeError):
    """A value given by the user has the wrong type."""


class GraphError(InvalidInputError):
    """The formation control graph or the constraint graph is malformed."""


class ConditionOneError(InvalidInputError):
    """The formation set-points violate condition (1) of the paper."""


class ExperimentError(InvalidInputError):
    """An experiment file is malformed (the message names the file and key)."""


class OutputFolderError(InvalidInputError):
    """An output folder holds files a command will not replace (the message says which).

    Nothing has been written when it is raised.
    """


class InfeasibleQP(QPFormationError):
    """A robot's QP has no solution that keeps its hard rows.

    Attributes
    ----------
    robot : str
        The robot whose problem is infeasible.
    rows : tuple of str
        Labels of the rows involved.
    """

    def __init__(self, message: str, robot: str = "", rows: tuple[str, ...] = ()):
        super().__init__(message)
        self.robot = robot
        self.rows = rows


class SolverError(QPFormationError):
    """A QP backend failed (its own exception is chained as ``__cause__``)."""


class BackendNotAvailable(QPFormationError, ImportError):
    """A QP backend or solver was asked for but is not installed."""


class MissingExtraError(QPFormationError, ImportError):
    """An optional dependency is not installed; the message names the extra to install."""


class QPFormationWarning(UserWarning):
    """Root of the warnings this library emits."""


class UnsafeStartWarning(QPFormationWarning):
    """A robot starts inside the unsafe region of one of its constraints."""


class CriticalSetpointWarning(QPFormationWarning):
    """A formation set-point lies in a constraint's critical region, not its safe one."""
