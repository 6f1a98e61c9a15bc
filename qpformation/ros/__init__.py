"""Runs as ROS 2 data: bags and MCAP files out and in, a live view, a ROS 2 node.

A run (:class:`~qpformation.SimResult`) is exported with :func:`export_mcap` or
:func:`export_rosbag2` (``SimResult.to_mcap`` / ``to_rosbag2``, ``qpformation
export``) as standard ROS 2 messages on the topics of :data:`TOPICS`, frame
:data:`FRAME`, stamped by the simulation clock; :func:`read_run` reads a recording of
robots' poses back into a ``SimResult``, and :func:`replay_scenario` starts a scenario
where a recording starts. The file formats need the ``ros`` extra (``pip install
"qpformation[ros]"``: rosbags, mcap, mcap-ros2-support), loaded when first used.
:mod:`qpformation.ros.live` streams a stepped run to Foxglove (the ``live`` extra);
:mod:`qpformation.ros.node` is the sampled filter as a ROS 2 node.
"""

from __future__ import annotations

import os
from pathlib import Path

from .._validate import checked_arguments
from ..errors import InvalidTypeError
from ..sim.result import SimResult
from .messages import Layout, Sample, latched_messages, result_messages, sample_messages
from .recorded import POSE_TYPES, read_run, replay_scenario
from .topics import FRAME, PREFIX, TOPICS, Topic, robot_topic

__all__ = ["FRAME", "POSE_TYPES", "PREFIX", "TOPICS", "Layout", "Sample", "Topic",
           "export", "export_mcap", "export_rosbag2", "latched_messages", "read_run",
           "replay_scenario", "result_messages", "robot_topic", "sample_messages"]


def _result(result: object, who: str) -> SimResult:
    if not isinstance(result, SimResult):
        raise InvalidTypeError(f"{who} takes a SimResult, got {type(result).__name__}")
    return result


@checked_arguments
def export_mcap(result: SimResult, path: str | os.PathLike[str], *, force: bool = False,
                start: float = 0.0, distro: str = "jazzy") -> Path:
    """Write a run as one MCAP file (:meth:`~qpformation.SimResult.to_mcap`).

    Examples
    --------
    >>> import qpformation as qf
    >>> result = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> from qpformation.ros import export_mcap, read_run
    >>> path = export_mcap(result, folder / "run.mcap")
    >>> read_run(path).positions.shape                  # the poses, read back
    (21, 3, 2)
    """
    return _result(result, "export_mcap").to_mcap(path, force=force, start=start,
                                                  distro=distro)


@checked_arguments
def export_rosbag2(result: SimResult, path: str | os.PathLike[str], *, force: bool = False,
                   start: float = 0.0, distro: str = "jazzy", storage: str = "mcap") -> Path:
    """Write a run as a rosbag2 bag folder (:meth:`~qpformation.SimResult.to_rosbag2`).

    Examples
    --------
    >>> import qpformation as qf
    >>> result = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> from qpformation.ros import export_rosbag2
    >>> export_rosbag2(result, folder / "run_bag").is_dir()
    True
    """
    return _result(result, "export_rosbag2").to_rosbag2(path, force=force, start=start,
                                                        distro=distro, storage=storage)


@checked_arguments
def export(result: SimResult, path: str | os.PathLike[str], *, force: bool = False,
           start: float = 0.0, distro: str = "jazzy", storage: str = "mcap") -> Path:
    """Write a run as an MCAP file if ``path`` ends in ``.mcap``, else as a bag folder.

    Parameters
    ----------
    result : SimResult
    path : str or Path
        ``run.mcap`` (one file) or ``run_bag`` (a rosbag2 folder).
    force : bool
        Replace a file or bag already there.
    start : float
        The stamp [s] of ``t = 0``.
    distro : str
        ``"jazzy"`` or ``"humble"``.
    storage : str
        A bag's storage, ``"mcap"`` or ``"sqlite3"``.

    Raises
    ------
    ExportError
        The path exists and ``force`` is not given, or cannot be written.

    Examples
    --------
    >>> import qpformation as qf
    >>> result = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> from qpformation.ros import export
    >>> export(result, folder / "run.mcap").name
    'run.mcap'
    """
    if Path(os.fspath(path)).suffix == ".mcap":
        return export_mcap(result, path, force=force, start=start, distro=distro)
    return export_rosbag2(result, path, force=force, start=start, distro=distro,
                          storage=storage)
