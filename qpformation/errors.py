"""One exception tree rooted at :class:`QPFormationError`, and the warnings.

The warnings are written in ``qpformation._warnings`` and are this module's as well
(their ``__module__`` is this one): import them from here.

Every error raised for bad input is a :class:`QPFormationError` and also a
:class:`ValueError` (or a :class:`TypeError` for a wrong type); its message names
the robot, edge or field at fault.
"""

from __future__ import annotations

from ._warnings import (
    CriticalBandWarning,
    CriticalSetpointWarning,
    QPFormationWarning,
    SampledFixedPointWarning,
    SensingRangeWarning,
    UnsafeStartWarning,
    WorkerDiedWarning,
)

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
    "UserFunctionError",
    "UserFunctionTypeError",
    "WorkerDiedWarning",
]


class QPFormationError(Exception):
    """Root of every error this library raises.

    Examples
    --------
    >>> import qpformation as qf
    >>> try:
    ...     qf.FormationGraph(lead="A", goal=(0.0, 5.0), edges=[("A", "A", (0.0, -1.0))])
    ... except qf.QPFormationError as err:
    ...     print(type(err).__name__)
    GraphError
    """


class InvalidInputError(QPFormationError, ValueError):
    """A value given by the user is out of range, inconsistent or unknown.

    Examples
    --------
    >>> import qpformation as qf
    >>> try:
    ...     qf.RangeConstraint("R2", "R1", radius=1.0, critical_radius=1.3)
    ... except qf.InvalidInputError as err:
    ...     print(type(err).__name__)
    InvalidInputError
    """


class InvalidTypeError(QPFormationError, TypeError):
    """A value given by the user has the wrong type.

    Examples
    --------
    >>> import qpformation as qf
    >>> try:
    ...     qf.RangeConstraint("R2", "R1", radius="far")
    ... except qf.errors.InvalidTypeError as err:
    ...     print(type(err).__name__)
    InvalidTypeError
    """


class GraphError(InvalidInputError):
    """The formation control graph or the constraint graph is malformed.

    Examples
    --------
    >>> import qpformation as qf
    >>> try:
    ...     qf.FormationGraph(lead="A", goal=(0.0, 5.0),
    ...                       edges=[("A", "B", (0.0, -1.0)), ("B", "A", (0.0, 1.0))])
    ... except qf.errors.GraphError as err:
    ...     print(type(err).__name__)
    GraphError
    """


class ConditionOneError(InvalidInputError):
    """The formation set-points violate condition (1) of the paper.

    Examples
    --------
    >>> import qpformation as qf
    >>> f = qf.FormationGraph(lead="A", goal=(0.0, 5.0), edges=[("A", "B", (0.0, -2.0))])
    >>> try:
    ...     qf.Scenario(formation=f, initial={"A": (0.0, 0.0), "B": (0.0, -1.0)},
    ...                 constraints=[qf.RangeConstraint("B", "A", radius=1.6, critical_radius=1.3)])
    ... except qf.errors.ConditionOneError as err:
    ...     print(type(err).__name__)
    ConditionOneError
    """


class UserFunctionError(InvalidInputError):
    """A function the user handed the library raised, or returned other than its numbers.

    A filter's ``nominal``, an environment's ``reward``, a constraint's ``g`` and
    gradients (:class:`ConstraintFunctionError`): the message names the function and,
    for a value, the shape it must have; an exception the function itself raised is
    chained as ``__cause__``.

    Examples
    --------
    >>> import qpformation as qf
    >>> issubclass(qf.errors.UserFunctionError, qf.InvalidInputError)
    True
    """


class UserFunctionTypeError(UserFunctionError, InvalidTypeError):
    """A function the user handed the library returned other than numbers (a string, ``None``).

    Examples
    --------
    >>> import qpformation as qf
    >>> issubclass(qf.errors.UserFunctionTypeError, TypeError)
    True
    """


class CollisionStartError(InvalidInputError):
    """Two robots start closer than a scenario's :class:`~qpformation.Collisions` distance.

    Examples
    --------
    >>> import qpformation as qf
    >>> issubclass(qf.errors.CollisionStartError, qf.InvalidInputError)
    True
    """


class SensingRadiusError(InvalidInputError):
    """A sensing radius is too short for the guarantee that no two robots touch.

    Examples
    --------
    >>> import qpformation as qf
    >>> issubclass(qf.errors.SensingRadiusError, qf.InvalidInputError)
    True
    """


class ConstraintFunctionError(UserFunctionError):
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

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> bad = qf.ConvexConstraint("R1", "R2", g=lambda qs, qt: np.nan,
    ...                           grad_source=lambda qs, qt: np.zeros(2),
    ...                           grad_target=lambda qs, qt: np.zeros(2), threshold=-0.1)
    >>> try:
    ...     qf.ConvexConstraint.evaluate_many([bad], np.zeros((1, 2)), np.ones((1, 2)))
    ... except qf.errors.ConstraintFunctionError as err:
    ...     print(err.constraint)
    R1->R2
    """

    def __init__(self, message: str, constraint: str = "", function: str = ""):
        super().__init__(message)
        self.constraint = constraint
        self.function = function


class ConstraintFunctionTypeError(ConstraintFunctionError, UserFunctionTypeError):
    """A user constraint's function returned a value of the wrong type (not numbers).

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> bad = qf.ConvexConstraint("R1", "R2", g=lambda qs, qt: "far",
    ...                           grad_source=lambda qs, qt: np.zeros(2),
    ...                           grad_target=lambda qs, qt: np.zeros(2), threshold=-0.1)
    >>> try:
    ...     qf.ConvexConstraint.evaluate_many([bad], np.zeros((1, 2)), np.ones((1, 2)))
    ... except qf.errors.ConstraintFunctionError as err:
    ...     print(type(err).__name__, err.constraint)
    ConstraintFunctionTypeError R1->R2
    """


class NavigationFunctionError(InvalidInputError):
    """``κ`` is too small for a sphere world's function to be a navigation function.

    Examples
    --------
    >>> import qpformation as qf
    >>> issubclass(qf.errors.NavigationFunctionError, qf.InvalidInputError)
    True
    """


class ExperimentError(InvalidInputError):
    """An experiment file is malformed (the message names the file and key).

    Examples
    --------
    >>> import qpformation as qf
    >>> from qpformation.experiment import parse_experiment
    >>> try:
    ...     parse_experiment('[experiment]\\nnaem = "x"')
    ... except qf.errors.ExperimentError as err:
    ...     print(err)
    <experiment>: experiment.naem: unknown key; did you mean 'name'? ...
    """


class ResultFileError(InvalidInputError):
    """A result file is unreadable, truncated, corrupt or not a qpformation result.

    Attributes
    ----------
    path : str
        The file.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import qpformation as qf
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "result.npz"
    >>> _ = path.write_text("not a result")
    >>> try:
    ...     qf.SimResult.load(path)
    ... except qf.errors.ResultFileError as err:
    ...     print(type(err).__name__)
    ResultFileError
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

    Examples
    --------
    >>> import qpformation as qf
    >>> err = qf.errors.ExportError("run.mcap exists; give force=True", path="run.mcap")
    >>> err.path
    'run.mcap'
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

    Examples
    --------
    >>> import qpformation as qf
    >>> err = qf.errors.RecordingError("no poses", path="run.mcap",
    ...                                missing=("/qpformation/R1/pose",))
    >>> err.missing
    ('/qpformation/R1/pose',)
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

    Examples
    --------
    >>> import qpformation as qf
    >>> from qpformation import limits
    >>> try:
    ...     limits.check_instances(10 ** 12)
    ... except qf.errors.ResourceLimitError as err:
    ...     print(type(err).__name__)
    ResourceLimitError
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

    Examples
    --------
    >>> import qpformation as qf
    >>> err = qf.errors.NonFiniteError("R2's command is NaN", robot="R2", t=3.5, quantity="command")
    >>> err.robot, err.t, isinstance(err, qf.InvalidInputError)
    ('R2', 3.5, True)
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

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> env = qf.FormationEnv(qf.scenarios.paper_line(duration=1.0), qf.QPSafetyFilter())
    >>> try:
    ...     env.step(np.zeros((3, 2)))
    ... except qf.errors.ResetNeededError as err:
    ...     print(type(err).__name__)
    ResetNeededError
    """


class RunEndedError(ResetNeededError):
    """A stepped run or an environment was stepped after its episode ended.

    :class:`~qpformation.FormationEnv` past its duration; a Gymnasium or PettingZoo
    environment of :mod:`qpformation.envs` after it terminated or was truncated.

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> env = qf.FormationEnv(qf.scenarios.paper_line(duration=0.1), qf.QPSafetyFilter())
    >>> views = env.reset()
    >>> while not env.done:
    ...     views, info = env.step(np.zeros((3, 2)))
    >>> try:
    ...     env.step(np.zeros((3, 2)))
    ... except qf.errors.RunEndedError as err:
    ...     print(type(err).__name__)
    RunEndedError
    """


class BatchError(InvalidInputError):
    """Scenarios (or their networks) cannot be simulated together; the message says why.

    Examples
    --------
    >>> import qpformation as qf
    >>> issubclass(qf.errors.BatchError, qf.InvalidInputError)
    True
    """


class OutputFolderError(InvalidInputError):
    """An output folder holds files a command will not replace, or cannot be written.

    The message says which files. Raised by the checks before a command writes, nothing
    has been written; raised by a write that failed mid-run (a full disk), it says
    how many runs are saved and how to finish.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> import qpformation as qf
    >>> from qpformation.experiment import compare
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / "mine.txt").write_text("not a result")
    >>> try:
    ...     compare("paper", folder, jobs=1, progress=False)
    ... except qf.errors.OutputFolderError as err:
    ...     print(type(err).__name__)
    OutputFolderError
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

    Examples
    --------
    >>> import qpformation as qf
    >>> err = qf.errors.ClusterError("scheduler lost", address="tcp://host:8786", saved=4, total=10)
    >>> err.saved, err.total, isinstance(err, qf.QPFormationError)
    (4, 10, True)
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

    Examples
    --------
    >>> import qpformation as qf
    >>> issubclass(qf.InfeasibleQP, qf.QPFormationError)
    True
    """

    def __init__(self, message: str, robot: str = "", rows: tuple[str, ...] = ()):
        super().__init__(message)
        self.robot = robot
        self.rows = rows


class SolverError(QPFormationError):
    """A QP backend failed (its own exception is chained as ``__cause__``).

    Examples
    --------
    >>> import qpformation as qf
    >>> issubclass(qf.errors.SolverError, qf.QPFormationError)
    True
    """


class BackendNotAvailable(QPFormationError, ImportError):
    """A QP backend or solver was asked for but is not installed.

    Examples
    --------
    >>> import qpformation as qf
    >>> issubclass(qf.errors.BackendNotAvailable, qf.QPFormationError)
    True
    >>> "exact" in qf.qp.available_backends()       # the backends installed here
    True
    """


class MissingExtraError(QPFormationError, ImportError):
    """An optional dependency is not installed; the message names the extra to install.

    Examples
    --------
    >>> import qpformation as qf
    >>> issubclass(qf.errors.MissingExtraError, ImportError)     # ``except ImportError`` works
    True
    """
