"""One exception tree rooted at :class:`QPFormationError`, and the warnings.

Every error raised for bad input is a :class:`QPFormationError` and also a
:class:`ValueError` (or a :class:`TypeError` for a wrong type); its message names
the robot, edge or field at fault.
"""

from __future__ import annotations

__all__ = [
    "BackendNotAvailable",
    "BatchError",
    "ClusterError",
    "CollisionStartError",
    "ConditionOneError",
    "ConstraintFunctionError",
    "ConstraintFunctionTypeError",
    "CriticalBandWarning",
    "CriticalSetpointWarning",
    "SampledFixedPointWarning",
    "ExperimentError",
    "ExportError",
    "GraphError",
    "InfeasibleQP",
    "InvalidInputError",
    "InvalidTypeError",
    "NavigationFunctionError",
    "NonFiniteError",
    "MissingExtraError",
    "OutputFolderError",
    "QPFormationError",
    "QPFormationWarning",
    "RecordingError",
    "ResetNeededError",
    "ResourceLimitError",
    "ResultFileError",
    "RunEndedError",
    "SensingRadiusError",
    "SensingRangeWarning",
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


class CollisionStartError(InvalidInputError):
    """Two robots start closer than a scenario's :class:`~qpformation.Collisions` distance."""


class SensingRadiusError(InvalidInputError):
    """A sensing radius is too short for the guarantee that no two robots touch."""


class ConstraintFunctionError(InvalidInputError):
    """A user constraint's function raised, or returned something other than numbers.

    The message names the constraint edge, the function (``g``, ``grad_source``
    or ``grad_target``) and the positions it was called at; an exception the
    function itself raised is chained as ``__cause__``.

    Attributes
    ----------
    constraint : str
        Label ``'source->target'`` of the constraint edge.
    function : str
        Name of the function at fault.
    """

    def __init__(self, message: str, constraint: str = "", function: str = ""):
        super().__init__(message)
        self.constraint = constraint
        self.function = function


class ConstraintFunctionTypeError(ConstraintFunctionError, InvalidTypeError):
    """A user constraint's function returned a value of the wrong type (not numbers)."""


class NavigationFunctionError(InvalidInputError):
    """``κ`` is too small for a sphere world's function to be a navigation function."""


class ExperimentError(InvalidInputError):
    """An experiment file is malformed (the message names the file and key)."""


class ResultFileError(InvalidInputError):
    """A result file is unreadable, truncated, corrupt or not a qpformation result.

    Attributes
    ----------
    path : str
        The file.
    """

    def __init__(self, message: str, path: str = ""):
        super().__init__(message)
        self.path = path


class ExportError(InvalidInputError):
    """A run cannot be exported to the path given (it exists, or it is not writable).

    Attributes
    ----------
    path : str
        The export's path.
    """

    def __init__(self, message: str, path: str = ""):
        super().__init__(message)
        self.path = path


class RecordingError(InvalidInputError):
    """A recording (a ROS 2 bag or an MCAP file) cannot be read as the robots' run.

    Raised for a file that is not a recording, topics that are missing (the message
    names them and the topics found), timestamps out of order (naming the topic and
    the sample), or robots that the recording and the mapping given do not share.

    Attributes
    ----------
    path : str
        The recording.
    missing : tuple of str
        Topics (or robots) asked for and not found.
    found : tuple of str
        Topics the recording holds.
    """

    def __init__(self, message: str, path: str = "", missing: tuple[str, ...] = (),
                 found: tuple[str, ...] = ()):
        super().__init__(message)
        self.path = path
        self.missing = missing
        self.found = found


class ResourceLimitError(InvalidInputError):
    """A request would take more memory or steps than the budget of :mod:`qpformation.limits`.

    The message gives the size asked for, the limit, and the name of the limit.
    """


class NonFiniteError(InvalidInputError):
    """A command, position or constraint value of a run is NaN or infinite.

    Raised at the sample where it first appears, naming the robot (or the
    constraint edge) and the time; typically a gain, a user function or a value
    that overflows float64.

    Attributes
    ----------
    robot : str
        The robot (or constraint edge label) at fault.
    t : float
        Time [s] of the sample.
    quantity : str
        What is not finite (``"command"``, ``"position"``, ...).
    """

    def __init__(self, message: str, robot: str = "", t: float = float("nan"),
                 quantity: str = ""):
        super().__init__(message)
        self.robot = robot
        self.t = t
        self.quantity = quantity


class ResetNeededError(InvalidInputError):
    """A stepped run or an environment was stepped, or read, with no episode in progress.

    Raised before the first ``reset()``; its subclass :class:`RunEndedError` after
    the episode has ended. Call ``reset()`` and step again.
    """


class RunEndedError(ResetNeededError):
    """A stepped run or an environment was stepped after its episode ended.

    :class:`~qpformation.FormationEnv` past its duration; a Gymnasium or PettingZoo
    environment of :mod:`qpformation.envs` after it terminated or was truncated.
    """


class BatchError(InvalidInputError):
    """Scenarios (or their networks) cannot be simulated together; the message says why."""


class OutputFolderError(InvalidInputError):
    """An output folder holds files a command will not replace, or cannot be written.

    The message says which files. Raised by the checks before a command writes, nothing
    has been written; raised by a write that failed mid-run (a full disk), it says
    how many runs are saved and how to finish.
    """


class ClusterError(QPFormationError):
    """A Dask cluster stopped a comparison mid-run: its scheduler was lost, or it failed a task.

    Every run finished before is saved in the output folder, which stays unfinished
    (``experiment.json`` says ``"complete": false``); the message gives the command
    that finishes the comparison.

    Attributes
    ----------
    address : str
        The scheduler's address.
    saved : int
        Finished runs in the output folder.
    total : int
        Runs of the experiment.
    out : str
        The output folder.
    command : str
        The command that runs the others (``qpformation compare ... --resume``).
    """

    def __init__(self, message: str, address: str = "", saved: int = 0, total: int = 0,
                 out: str = "", command: str = ""):
        super().__init__(message)
        self.address = address
        self.saved = saved
        self.total = total
        self.out = out
        self.command = command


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


class CriticalBandWarning(QPFormationWarning):
    """A constraint's critical band is thinner than one control period's travel.

    Its robots can then cross from SAFE to UNSAFE between two samples, and the
    CRITICAL law (eq. 5) never acts; a smaller ``dt`` or a wider band avoids it.
    """


class SampledFixedPointWarning(QPFormationWarning):
    """The sampled filter's rows hold a constraint deeper inside than its critical band.

    With ``safety="sampled"`` a robot may move outwards on a row only while
    ``ĝ < g* = −2L·dt²·v²/γ``; where ``g*`` is below the constraint's threshold ``δ``,
    the filter holds the edge in its safe region and the team can crawl (a larger
    ``γ``, a smaller ``dt`` or a wider band avoids it).
    """


class CriticalSetpointWarning(QPFormationWarning):
    """A formation set-point lies in a constraint's critical region, not its safe one."""


class SensingRangeWarning(QPFormationWarning):
    """A constraint's radius is beyond the robots' sensing range.

    Its two robots can then be within the constraint yet unseen by each other, and
    the constraint can be broken while each holds an old view of the other.
    """
