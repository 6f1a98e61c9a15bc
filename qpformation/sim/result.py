"""A simulated run: arrays over time plus names and metadata, saved and loaded without pickle."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from .._io import atomic_write
from .._validate import checked_arguments, legal_path
from ..controllers.base import Controller
from ..errors import InvalidTypeError, ResultFileError
from ..model import guards
from ..model.modes import Mode
from ..model.potentials import gradients
from ..model.world import NavigationFunction, SphereWorld
from . import resultfile as _resultfile

__all__ = ["SimResult"]


FloatArray = NDArray[np.float64]


@checked_arguments
@dataclass(eq=False)
class SimResult:
    """A simulated run: arrays over time plus names and metadata.

    Shapes use ``T`` samples (``t = 0, dt, ..., duration``), ``n`` robots (in
    ``robots`` order) and ``m`` constraint edges (in ``constraint_labels`` order).

    Attributes
    ----------
    robots : tuple of str
    t : ndarray (T,)
        Times [s].
    positions : ndarray (T, n, 2)
        Reference-point positions [m].
    commands : ndarray (T, n, 2)
        Controller commands [m/s] computed at each sample.
    velocities : ndarray (T, n, 2)
        Applied reference-point velocities [m/s] over ``[t_k, t_k+1)`` (the last
        sample: zero).
    modes : ndarray of int8 (T, n)
        :class:`~qpformation.Mode` values.
    alpha : ndarray (T, n)
        ``α`` of eq. 5 (NaN when not CRITICAL).
    constraint_values : ndarray (T, m)
        True ``g`` of every constraint edge.
    constraint_labels : tuple of str
    delta : ndarray (m,)
        Thresholds ``δ``.
    speed_factor : ndarray (T, n)
        Multiplier the faults applied to each robot (1 = unaffected).
    states, inputs : ndarray (T, n, s), (T, n, k)
        The robot model's state and inputs (``state_names``, ``input_names``).
    limited : ndarray of bool (T, n)
        Whether a model limit bound.
    control_time : ndarray (T,)
        Wall time of the controller's team step [s].
    info : dict of str to ndarray (T, n) or (T, m)
        Per-robot controller facts, stacked over time; where the sensor held an old
        view of a neighbour at some sample (out of range, lost, silent), also its
        freshness flags ``seen_leader`` (T, n), ``seen_source`` and ``seen_target``
        (T, m), bool (:class:`~qpformation.controllers.Views`); absent, every view
        was fresh.
    faults : list of dict
        The fault timeline (type, robot, start, duration).
    meta : dict
        The scenario, the controller, the network's arrays, the library version.

    Raises
    ------
    NonFiniteError
        A position, state, command, velocity or constraint value is NaN or
        infinite; the message names the robot (or edge) and the earliest time.

    Examples
    --------
    >>> import qpformation as qf
    >>> result = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    >>> result.robots, float(result.t[-1]), result.positions.shape
    (('R1', 'R2', 'R3'), 1.0, (21, 3, 2))
    >>> result.constraint_values.shape          # samples, constraint edges
    (21, 2)
    """

    robots: tuple[str, ...]
    t: FloatArray
    positions: FloatArray
    commands: FloatArray
    velocities: FloatArray
    modes: NDArray[np.int8]
    alpha: FloatArray
    constraint_values: FloatArray
    constraint_labels: tuple[str, ...]
    delta: FloatArray
    speed_factor: FloatArray
    states: FloatArray
    inputs: FloatArray
    limited: NDArray[np.bool_]
    control_time: FloatArray
    info: dict[str, NDArray[Any]] = field(default_factory=dict)
    faults: list[dict[str, Any]] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)

    _ARRAYS = ("t", "positions", "commands", "velocities", "modes", "alpha",
               "constraint_values", "delta", "speed_factor", "states", "inputs", "limited",
               "control_time")

    def __post_init__(self) -> None:
        guards.check_history(
            self.robots, self.t,
            {"position": self.positions, "state": self.states, "command": self.commands,
             "velocity": self.velocities},
            self.constraint_labels, {"constraint value": self.constraint_values})

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return float(self.meta["dt"])

    @property
    def controller(self) -> str:
        """Name of the controller."""
        return str(self.meta.get("controller", {}).get("name", ""))

    @property
    def leader(self) -> NDArray[np.intp]:
        """Row of each robot's leader (the lead's own row for the lead)."""
        return np.asarray(self.meta["leader"], dtype=np.intp)

    @property
    def lead(self) -> int:
        """Row of the lead robot."""
        return int(self.meta["lead"])

    @property
    def offset(self) -> FloatArray:
        """Set-point offsets (n, 2) [m]."""
        return np.asarray(self.meta["offset"], dtype=float)

    @property
    def goal(self) -> FloatArray:
        """The lead's goal (2,) [m]; with several teams, each lead's (L, 2) in row order."""
        return np.asarray(self.meta["goal"], dtype=float)

    @property
    def is_lead(self) -> NDArray[np.bool_]:
        """Which robots lead a team (n,): one, unless the scenario has several trees."""
        rows = self.meta.get("leads", [self.lead])
        out = np.zeros(len(self.robots), dtype=bool)
        out[np.asarray(rows, dtype=np.intp)] = True
        return out

    @property
    def source(self) -> NDArray[np.intp]:
        """Row of each constraint edge's source."""
        return np.asarray(self.meta["source"], dtype=np.intp)

    @property
    def target(self) -> NDArray[np.intp]:
        """Row of each constraint edge's target."""
        return np.asarray(self.meta["target"], dtype=np.intp)

    @property
    def headings(self) -> FloatArray | None:
        """Headings (T, n) [rad] if the model has them."""
        names = list(self.meta.get("state_names", []))
        return self.states[:, :, names.index("theta")] if "theta" in names else None

    @property
    def models(self) -> tuple[str, ...]:
        """Each robot's model class name (n,), from :attr:`meta` (``""`` where unknown)."""
        robot = self.meta.get("scenario", {}).get("robot", {})
        if not isinstance(robot, dict):
            return ("",) * len(self.robots)
        if robot.get("type") == "MixedTeam":
            each = robot.get("robots", {})
            return tuple(str(each.get(r, {}).get("type", "")) for r in self.robots)
        return (str(robot.get("type", "")),) * len(self.robots)

    @property
    def navigation(self) -> NavigationFunction | None:
        """The lead's navigation function in its scenario's sphere world, or None (free space).

        Rebuilt from the scenario's description in :attr:`meta` (its world, ``κ`` and
        goal), so it is the very function the run's lead followed.
        """
        world = self.meta.get("scenario", {}).get("world")
        if not world:
            return None
        key = (id(self.meta), id(world))
        cached = self.__dict__.get("_navigation")
        if cached is not None and cached[0] == key:
            return cached[1]  # type: ignore[no-any-return]
        sw = SphereWorld(bounds=(tuple(world["bounds"][0]), float(world["bounds"][1])),
                         obstacles=[(tuple(c), float(r)) for c, r in world["obstacles"]],
                         name=str(world.get("name", "world")))
        nav = NavigationFunction(sw, tuple(self.goal.tolist()), float(world["kappa"]))
        self.__dict__["_navigation"] = (key, nav)
        return nav

    def potential_gradients(self) -> FloatArray:
        """``∇φ`` of every robot at every sample (T, n, 2) [m], on the true positions.

        The laws' own computation (:func:`~qpformation.model.potentials.gradients`):
        the followers' ``q − (q_leader + offset)`` and the lead's ``q − q_goal``, or its
        scaled navigation-function gradient in a world (:attr:`navigation`).
        """
        q = self.positions
        is_lead = self.is_lead
        return gradients(q, q.take(np.asarray(self.leader), axis=1), self.offset, self.goal,
                         is_lead, (self.navigation,) * int(is_lead.sum()))

    def setpoints(self) -> FloatArray:
        """Each robot's set-point over time (T, n, 2) [m] (the lead's: its goal)."""
        # take along the robots' axis: the same values as [:, leader], far faster
        sp = self.positions.take(np.asarray(self.leader), axis=1) + self.offset
        sp[:, self.is_lead] = self.goal.reshape(-1, 2)
        return sp

    def edge_distances(self) -> FloatArray:
        """Distance between the two robots of every constraint edge (T, m) [m]."""
        q = self.positions
        d = q.take(np.asarray(self.target), axis=1) - q.take(np.asarray(self.source), axis=1)
        return np.asarray(np.linalg.norm(d, axis=-1))

    @checked_arguments
    def to_frame(self) -> pd.DataFrame:
        """Long format: one row per (time, robot)."""
        T, n = self.modes.shape
        df = pd.DataFrame({
            "t": np.repeat(self.t, n),
            "robot": np.tile(np.array(self.robots, dtype=object), T),
            "x": self.positions[:, :, 0].ravel(), "y": self.positions[:, :, 1].ravel(),
            "ux": self.commands[:, :, 0].ravel(), "uy": self.commands[:, :, 1].ravel(),
            "vx": self.velocities[:, :, 0].ravel(), "vy": self.velocities[:, :, 1].ravel(),
            "mode": pd.Categorical.from_codes(self.modes.ravel().astype(int),
                                              [m.name for m in Mode]),
            "alpha": self.alpha.ravel(),
            "speed_factor": self.speed_factor.ravel(),
        })
        for key, arr in self.info.items():
            if arr.ndim == 2 and arr.shape == (T, n):
                df[key] = arr.ravel()
        return df

    def constraints_frame(self) -> pd.DataFrame:
        """Long format: one row per (time, constraint edge) with ``g`` and distance."""
        T, m = self.constraint_values.shape
        return pd.DataFrame({
            "t": np.repeat(self.t, m),
            "constraint": np.tile(np.array(self.constraint_labels, dtype=object), T),
            "g": self.constraint_values.ravel(),
            "delta": np.tile(self.delta, T),
            "distance": self.edge_distances().ravel(),
        })

    @checked_arguments
    def save(self, path: str | Path) -> Path:
        """Write a portable ``.npz`` file (no pickle) that :meth:`load` reads back exactly.

        The file is written to a temporary name and renamed, so a crash never leaves
        a half-written file under ``path``.

        Raises
        ------
        ResultFileError
            The file cannot be written (no such folder, a folder of that name, no
            permission); the message names it.
        """
        if not isinstance(path, (str, os.PathLike)) or str(path) == "":
            raise InvalidTypeError(f"SimResult.save takes a file's path, got {path!r}")
        path = legal_path(path, "SimResult.save", ResultFileError)
        arrays = {k: getattr(self, k) for k in self._ARRAYS}
        for k, a in self.info.items():
            arrays[f"info.{k}"] = np.asarray(a)
        meta = {"format": _resultfile.FORMAT, "format_version": _resultfile.FORMAT_VERSION,
                "robots": list(self.robots), "constraint_labels": list(self.constraint_labels),
                "faults": self.faults, "meta": self.meta}
        arrays["__meta__"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
        try:
            atomic_write(path, lambda fh: np.savez_compressed(fh, **arrays),  # type: ignore[arg-type]
                         mode="wb")
        except OSError as exc:
            raise ResultFileError(f"{path}: cannot write the result ({type(exc).__name__}: "
                                  f"{exc.strerror or exc})", str(path)) from exc
        return path

    @checked_arguments
    def to_mcap(self, path: str | os.PathLike[str], *, force: bool = False, start: float = 0.0,
                distro: str = "jazzy") -> Path:
        """Write the run as one MCAP file of ROS 2 messages (the ``ros`` extra).

        The topics, types and frame are those of :data:`qpformation.ros.TOPICS`; each
        sample ``t`` [s] is stamped ``start + t`` [s]. The file is written under a
        temporary name and renamed.

        Parameters
        ----------
        path : str or Path
            A file whose name ends in ``.mcap``.
        force : bool
            Replace a file already there.
        start : float
            The stamp [s] of ``t = 0`` (default 0; e.g. a wall-clock time to overlay
            the run on a recording).
        distro : str
            The ROS 2 distribution whose message definitions are written (``"jazzy"``
            or ``"humble"``).

        Raises
        ------
        ExportError
            The path exists and ``force`` is not given, is a folder, does not end in
            ``.mcap`` or its folder does not exist.
        MissingExtraError
            ``pip install "qpformation[ros]"`` is needed.
        """
        from ..ros.mcap_ import write_mcap  # the ros extra, loaded when used

        return write_mcap(self, path, force=force, start=start, distro=distro)

    @checked_arguments
    def to_rosbag2(self, path: str | os.PathLike[str], *, force: bool = False, start: float = 0.0,
                   distro: str = "jazzy", storage: str = "mcap") -> Path:
        """Write the run as a rosbag2 bag folder of ROS 2 messages (the ``ros`` extra).

        As :meth:`to_mcap`, in a bag folder (``metadata.yaml`` and one storage file,
        format version 9).

        Parameters
        ----------
        path : str or Path
            The bag's folder (a new one, or a bag to replace with ``force``).
        force : bool
            Replace a bag already there (never a folder of other files).
        start : float
            The stamp [s] of ``t = 0``.
        distro : str
            ``"jazzy"`` or ``"humble"``.
        storage : str
            ``"mcap"`` (the default of ROS 2 Iron and later) or ``"sqlite3"``.

        Raises
        ------
        ExportError
            The path exists and ``force`` is not given, is a file or a folder that is
            not a bag, or its folder does not exist.
        MissingExtraError
            ``pip install "qpformation[ros]"`` is needed.
        """
        from ..ros.rosbag2_ import write_bag  # the ros extra, loaded when used

        return write_bag(self, path, force=force, start=start, distro=distro, storage=storage)

    @classmethod
    @checked_arguments
    def load(cls, path: str | Path) -> SimResult:
        """Read a file written by :meth:`save`.

        Every member is checked (shapes against the robots, edges and samples the
        metadata names; values: finite where a run's are, modes that are
        :class:`~qpformation.Mode` values, rows that are robots) so that what loads
        can be summarised and plotted.

        Raises
        ------
        ResultFileError
            The file is missing, empty, truncated or corrupt, is not a result file,
            its metadata is not JSON or lacks a key, a member array is missing or has
            the wrong shape or values, or its arrays exceed
            :data:`qpformation.limits.MEMORY_BUDGET`; the message names the file and
            what is wrong.
        """
        if not isinstance(path, (str, os.PathLike)):
            raise InvalidTypeError(f"SimResult.load takes a path, got {path!r}")
        return cls(**_resultfile.read(legal_path(path, "SimResult.load", ResultFileError),
                                      cls._ARRAYS))


def controller_meta(controller: Controller) -> dict[str, Any]:
    out: dict[str, Any] = {"name": getattr(controller, "name", type(controller).__name__),
                           "class": type(controller).__name__}
    params = getattr(controller, "params", None)
    if callable(params):
        out["params"] = params()
    elif hasattr(controller, "__dataclass_fields__"):
        out["params"] = {k: getattr(controller, k) for k in controller.__dataclass_fields__
                         if not k.startswith("_")
                         and isinstance(getattr(controller, k), (int, float, str, bool,
                                                                 type(None)))}
    return out
