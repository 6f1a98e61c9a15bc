"""The one simulator every controller runs on, and its result.

Sample-and-hold: at ``t_k = k·dt`` the sensors produce every robot's views, the
controller computes the team's commands from them, and the robot model holds them
for one period, with its limits and the faults in force. Runs are deterministic
(sensing noise, if any, is drawn from ``seed``).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from . import __version__, _resultfile, guards
from ._io import atomic_write
from ._validate import checked_arguments, flag
from .controllers.base import Controller
from .dynamics import RobotModel
from .errors import InvalidInputError, InvalidTypeError, ResultFileError
from .faults import Fault, first_sample
from .modes import Mode
from .scenario import Network, Scenario
from .sensing import PerfectSensing

__all__ = ["SimResult", "simulate"]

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
        """The lead's goal (2,) [m]."""
        return np.asarray(self.meta["goal"], dtype=float)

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

    def setpoints(self) -> FloatArray:
        """Each robot's set-point over time (T, n, 2) [m] (the lead's: its goal)."""
        sp = self.positions[:, self.leader] + self.offset
        sp[:, self.lead] = self.goal
        return sp

    def edge_distances(self) -> FloatArray:
        """Distance between the two robots of every constraint edge (T, m) [m]."""
        d = self.positions[:, self.target] - self.positions[:, self.source]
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
        path = Path(path)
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
        return cls(**_resultfile.read(Path(path), cls._ARRAYS))


def _controller_meta(controller: Controller) -> dict[str, Any]:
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


@dataclass(eq=False)
class _Record:
    """The arrays one run of the step loop recorded (a team, or a union of teams)."""

    t: FloatArray
    positions: FloatArray
    commands: FloatArray
    velocities: FloatArray
    modes: NDArray[np.int8]
    alpha: FloatArray
    gvals: FloatArray
    factor: FloatArray
    states: FloatArray
    inputs: FloatArray
    limited: NDArray[np.bool_]
    ctime: FloatArray
    info: dict[str, NDArray[Any]]


class _FaultPlan:
    """The speed factors of the faults, per sample.

    A fault that keeps :meth:`Fault.active` acts on the samples
    ``first_sample(start, dt) <= k < first_sample(end, dt)``
    (:func:`~qpformation.faults.first_sample`, the computation the sensors use too),
    all such faults at once; with any other fault, every fault is checked one by one
    in the given order (the product of several factors on one robot is then taken in
    that order, as it is otherwise). A factor outside ``[0, 1]`` is refused at the
    sample it appears, naming the fault.
    """

    def __init__(self, fault_rows: Sequence[tuple[Fault, int]], dt: float):
        self.loop = list(fault_rows)
        self.dt = dt
        self.rows: NDArray[np.intp] | None = None
        if self.loop and all(type(f).active is Fault.active for f, _ in self.loop):
            self.rows = np.array([row for _, row in self.loop], dtype=np.intp)
            self.start = np.array([first_sample(f.start, dt) for f, _ in self.loop],
                                  dtype=float)
            self.end = np.array([first_sample(f.end, dt) for f, _ in self.loop], dtype=float)
            self.factor = np.array([_raw_factor(f) for f, _ in self.loop], dtype=float)
            self.bad = ~((self.factor >= 0.0) & (self.factor <= 1.0))

    def apply(self, k: int, t: float, factor: FloatArray) -> None:
        """Multiply ``factor`` (n,) by the faults' factors at sample ``k`` (time ``t`` [s])."""
        if self.rows is not None:
            on = (self.start <= k) & (k < self.end)
            if on.any():
                if self.bad.any() and (on & self.bad).any():
                    _factor(self.loop[int(np.flatnonzero(on & self.bad)[0])][0], t)
                np.multiply.at(factor, self.rows[on], self.factor[on])
            return
        for f, row in self.loop:
            if f.active(t):
                factor[row] *= _factor(f, t)


def _raw_factor(fault: Fault) -> float:
    """``fault.speed_factor()`` as a float, else an error naming the fault."""
    raw = fault.speed_factor()
    if isinstance(raw, bool) or not isinstance(raw, (int, float, np.integer, np.floating)):
        raise InvalidInputError(f"fault {fault!r}: speed_factor() must return a number in "
                                f"[0, 1], got {raw!r}")
    return float(raw)


def _factor(fault: Fault, t: float) -> float:
    """``fault.speed_factor()`` if it is in ``[0, 1]``, else an error naming it at ``t`` [s]."""
    x = _raw_factor(fault)
    if not 0.0 <= x <= 1.0:
        raise InvalidInputError(
            f"fault {fault!r} at t = {t:g} s: speed_factor() is {x}, outside [0, 1]; a fault "
            "may only slow a robot down or stop it (the sampled-time guarantee assumes it)")
    return x


class _Stepper:
    """One run's sample-and-hold, one sample at a time: the simulator's only step.

    At sample ``k`` (``t_k = k·dt``), :meth:`observe` gives the robots' views and
    :meth:`act` has the controller compute the team's commands from them, records
    the sample and, unless it is the last (``k = steps``), holds the commands for one
    period with the robot model's limits and the faults in force. ``exact`` says,
    for the whole team or per constraint edge, whether the views are the true
    positions, so that the ``g`` the controller saw is the true one.
    """

    def __init__(self, net: Network, model: RobotModel, sensor: Any, controller: Controller,
                 state: FloatArray, dt: float, steps: int, faults: _FaultPlan,
                 exact: bool | NDArray[np.bool_]):
        n, m = net.n, net.m
        T = steps + 1
        self.net, self.model, self.sensor, self.controller = net, model, sensor, controller
        self.state, self.dt, self.steps, self.faults = state, dt, steps, faults
        self.k = 0
        self.t = np.arange(T, dtype=np.float64) * dt
        self.positions = np.empty((T, n, 2))
        self.commands = np.empty((T, n, 2))
        self.velocities = np.zeros((T, n, 2))
        self.modes = np.empty((T, n), dtype=np.int8)
        self.alpha = np.empty((T, n))
        self.gvals = np.empty((T, m))
        self.factor = np.ones((T, n))
        self.states = np.empty((T, n, state.shape[1]))
        self.inputs = np.zeros((T, n, len(model.input_names)))
        self.limited = np.zeros((T, n), dtype=bool)
        self.ctime = np.empty(T)
        self.info: dict[str, NDArray[Any]] = {}
        self.every = isinstance(exact, (bool, np.bool_))
        self.exact = exact
        if not self.every:
            self.mask = np.asarray(exact, dtype=bool)
            if self.mask.all() or not self.mask.any():
                self.every, self.exact = True, bool(self.mask.all())

    @property
    def done(self) -> bool:
        """Whether every sample has been recorded."""
        return self.k > self.steps

    def observe(self) -> Any:
        """The views of sample ``k`` (the sensor advances: call once per sample)."""
        return self.sensor.observe(float(self.t[self.k]), self.state[:, :2])

    def act(self, views: Any, nominal: FloatArray | None = None) -> Any:
        """Compute, record and hold sample ``k``'s commands; the controller's output.

        ``nominal`` (n, 2) [m/s], if given, is passed to the controller's
        ``compute(network, views, nominal=...)``.
        """
        k, net, state = self.k, self.net, self.state
        t = float(self.t[k])
        q = state[:, :2]
        t0 = time.perf_counter()
        out = (self.controller.compute(net, views) if nominal is None
               else self.controller.compute(net, views, nominal=nominal))  # type: ignore[call-arg]
        self.ctime[k] = time.perf_counter() - t0
        guards.check_step(net, t, out.u, q)          # a NaN is named where it appears
        self.positions[k] = q
        self.states[k] = state
        self.commands[k] = out.u
        self.modes[k] = out.modes
        self.alpha[k] = out.alpha
        if self.every:
            self.gvals[k] = out.g if self.exact else net.constraint_values(q)
        else:
            self.gvals[k] = np.where(self.mask, out.g, net.constraint_values(q))
        info = self.info
        for key, val in (*out.info.items(), *views.seen().items()):
            arr = info.get(key)
            if arr is None:
                val = np.asarray(val)
                arr = info[key] = np.zeros((len(self.t),) + val.shape, dtype=val.dtype)
            arr[k] = val
        if k < self.steps:
            self.faults.apply(k, t, self.factor[k])
            st = self.model.step(state, out.u, self.dt, self.factor[k])
            self.state = st.state
            self.velocities[k] = st.velocity
            self.inputs[k] = st.inputs
            self.limited[k] = st.limited
        self.k = k + 1
        return out

    def record(self) -> _Record:
        """The samples recorded so far (all of them once :attr:`done`)."""
        k = self.k
        if k == len(self.t):
            return _Record(self.t, self.positions, self.commands, self.velocities, self.modes,
                           self.alpha, self.gvals, self.factor, self.states, self.inputs,
                           self.limited, self.ctime, self.info)
        return _Record(self.t[:k].copy(), self.positions[:k].copy(), self.commands[:k].copy(),
                       self.velocities[:k].copy(), self.modes[:k].copy(),
                       self.alpha[:k].copy(), self.gvals[:k].copy(), self.factor[:k].copy(),
                       self.states[:k].copy(), self.inputs[:k].copy(),
                       self.limited[:k].copy(), self.ctime[:k].copy(),
                       {key: a[:k].copy() for key, a in self.info.items()})


def _step_loop(net: Network, model: RobotModel, sensor: Any, controller: Controller,
               state: FloatArray, dt: float, steps: int, faults: _FaultPlan,
               exact: bool | NDArray[np.bool_], bar: Any = None) -> _Record:
    """Sample and hold for ``steps`` periods of ``dt`` [s] from ``state``: the recording."""
    stepper = _Stepper(net, model, sensor, controller, state, dt, steps, faults, exact)
    while not stepper.done:
        stepper.act(stepper.observe())
        if bar is not None:
            bar.update(1)
    return stepper.record()


def _progress_bar(controller: Controller, total: int) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=f"{getattr(controller, 'name', 'controller')}", unit="step")


def _make_sensor(scenario: Scenario, seed: int) -> Any:
    """A fresh sensor for one run of ``scenario`` seeded with ``seed``."""
    sensing = scenario.sensing if scenario.sensing is not None else PerfectSensing()
    return sensing.make(scenario.network, scenario.dt, seed, tuple(scenario.faults))


def _result(scenario: Scenario, controller: Controller, seed: int, rec: _Record,
            timing: dict[str, Any]) -> SimResult:
    """The run's :class:`SimResult` from its recording (``rec``: this team's rows only)."""
    net = scenario.network
    model = scenario.robot
    meta = {
        "version": __version__, "dt": scenario.dt, "duration": scenario.duration,
        "scenario": scenario.to_dict(), "controller": _controller_meta(controller),
        "lead": net.lead, "leader": net.leader.tolist(), "offset": net.offset.tolist(),
        "goal": net.goal.tolist(), "source": net.source.tolist(),
        "target": net.target.tolist(), "is_range": [type(c).__name__ == "RangeConstraint"
                                                    for c in net.constraints],
        "state_names": list(model.state_names), "input_names": list(model.input_names),
        "seed": seed,
        "timing": timing,
    }
    # a run says which views were held only where one was: flags that stayed True
    # everywhere are dropped, so a run's info does not depend on its sensor's kind
    info = {k: a for k, a in rec.info.items() if not (k in _SEEN and a.all())}
    return SimResult(
        robots=net.robots, t=rec.t, positions=rec.positions, commands=rec.commands,
        velocities=rec.velocities, modes=rec.modes, alpha=rec.alpha,
        constraint_values=rec.gvals,
        constraint_labels=tuple(c.label for c in net.constraints), delta=net.delta.copy(),
        speed_factor=rec.factor, states=rec.states, inputs=rec.inputs, limited=rec.limited,
        control_time=rec.ctime, info=info,
        faults=[f.to_dict() for f in scenario.faults], meta=meta)


_SEEN = ("seen_leader", "seen_source", "seen_target")


def _start(scenario: Scenario, controller: Controller, seed: int) -> _Stepper:
    """A fresh run of ``scenario``: its sensor, faults and initial state, at sample 0."""
    net = scenario.network
    sensor = _make_sensor(scenario, seed)
    controller.reset(net, scenario.dt)
    model = scenario.robot
    state = model.initial_state(scenario.initial_positions(), scenario.initial_headings())
    plan = _FaultPlan([(f, net.index(f.robot)) for f in scenario.faults], scenario.dt)
    # record the true g unless the sensor promises its views are the true positions
    exact = bool(getattr(sensor, "exact", False))
    return _Stepper(net, model, sensor, controller, state, scenario.dt, scenario.steps, plan,
                    exact)


@checked_arguments
def simulate(scenario: Scenario, controller: Controller, *, seed: int = 0,
             progress: bool = False) -> SimResult:
    """Run ``controller`` on ``scenario``.

    Parameters
    ----------
    scenario : Scenario
    controller : Controller
        Any object of the :class:`~qpformation.controllers.Controller` protocol.
    seed : int
        Seed of the sensing process (unused with perfect sensing).
    progress : bool
        Show a progress bar (tqdm) over the steps.

    Returns
    -------
    SimResult
        ``meta["timing"]`` holds the wall times [s] of the set-up (``"setup"``) and
        of the step loop (``"loop"``).

    See Also
    --------
    simulate_batch : many scenarios stepped together, each with this result.
    """
    if not isinstance(scenario, Scenario):
        raise InvalidTypeError(f"simulate() takes a Scenario, got {type(scenario).__name__}")
    if not isinstance(controller, Controller):
        raise InvalidTypeError(f"simulate() takes a controller, got {controller!r}")
    flag(progress, "simulate: progress")
    t_setup = time.perf_counter()
    stepper = _start(scenario, controller, seed)
    t_loop = time.perf_counter()
    bar = _progress_bar(controller, scenario.steps + 1) if progress else None
    try:
        while not stepper.done:
            stepper.act(stepper.observe())
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    t_done = time.perf_counter()
    return _result(scenario, controller, seed, stepper.record(),
                   {"setup": t_loop - t_setup, "loop": t_done - t_loop})
