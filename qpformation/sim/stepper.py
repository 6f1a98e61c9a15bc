"""The one step machinery: observe, act, record and hold one sample at a time."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..controllers.base import Controller, checked_output
from ..errors import InvalidInputError, InvalidTypeError
from ..model import guards
from ..model.faults import Fault, first_sample
from ..model.network import Network
from ..model.robots import RobotModel
from ..model.views import Views

__all__ = []


FloatArray = NDArray[np.float64]


@dataclass(eq=False)
class Record:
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
    #: Wall time [s] spent in each phase of the loop: ``"sensing"`` (the sensor's
    #: ``observe``), ``"control"`` (``controller.compute``, as ``ctime``) and
    #: ``"stepper"`` (the faults and the robot model's step); the rest of the loop is
    #: the recording and the checks.
    spent: dict[str, float] = field(default_factory=dict)


class FaultPlan:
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
            self.factor = np.array([raw_factor(f) for f, _ in self.loop], dtype=float)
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

    def apply_clocks(self, k: NDArray[np.intp], factor: FloatArray) -> None:
        """Multiply ``factor`` (n,) by the faults' factors, each robot at its own sample.

        ``k`` (n,) is the sample index of each robot's run (runs stepped together
        but reset apart, :class:`~qpformation.sim.vector.VectorStepper`); a fault acts
        on its robot as :meth:`apply` would at that robot's sample.
        """
        if self.rows is not None:
            kf = k[self.rows]
            on = (self.start <= kf) & (kf < self.end)
            if on.any():
                if self.bad.any() and (on & self.bad).any():
                    j = int(np.flatnonzero(on & self.bad)[0])
                    _factor(self.loop[j][0], float(kf[j]) * self.dt)
                np.multiply.at(factor, self.rows[on], self.factor[on])
            return
        for f, row in self.loop:
            t = float(k[row]) * self.dt
            if f.active(t):
                factor[row] *= _factor(f, t)


def raw_factor(fault: Fault) -> float:
    """``fault.speed_factor()`` as a float, else an error naming the fault."""
    raw = fault.speed_factor()
    if isinstance(raw, bool) or not isinstance(raw, (int, float, np.integer, np.floating)):
        raise InvalidInputError(f"fault {fault!r}: speed_factor() must return a number in "
                                f"[0, 1], got {raw!r}")
    return float(raw)


def _factor(fault: Fault, t: float) -> float:
    """``fault.speed_factor()`` if it is in ``[0, 1]``, else an error naming it at ``t`` [s]."""
    x = raw_factor(fault)
    if not 0.0 <= x <= 1.0:
        raise InvalidInputError(
            f"fault {fault!r} at t = {t:g} s: speed_factor() is {x}, outside [0, 1]; a fault "
            "may only slow a robot down or stop it (the sampled-time guarantee assumes it)")
    return x


class Stepper:
    """One run's sample-and-hold, one sample at a time: the simulator's only step.

    At sample ``k`` (``t_k = k·dt``), :meth:`observe` gives the robots' views and
    :meth:`act` has the controller compute the team's commands from them, records
    the sample and, unless it is the last (``k = steps``), holds the commands for one
    period with the robot model's limits and the faults in force. ``exact`` says,
    for the whole team or per constraint edge, whether the views are the true
    positions, so that the ``g`` the controller saw is the true one.
    """

    def __init__(self, net: Network, model: RobotModel, sensor: Any, controller: Controller,
                 state: FloatArray, dt: float, steps: int, faults: FaultPlan,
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
        self.spent = {"sensing": 0.0, "control": 0.0, "stepper": 0.0}
        names = tuple(model.state_names)
        self.theta = names.index("theta") if "theta" in names else None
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
        """The views of sample ``k`` (the sensor advances: call once per sample).

        A robot's own heading (``Views.heading``) is its state's ``theta``, exact.
        """
        t0 = time.perf_counter()
        views = self.sensor.observe(float(self.t[self.k]), self.state[:, :2])
        self.spent["sensing"] += time.perf_counter() - t0
        if not isinstance(views, Views):          # a user's sensing model
            raise InvalidTypeError(f"the sensor {type(self.sensor).__name__}.observe returned "
                                   f"{views!r:.80}; it must return Views")
        if self.theta is not None and getattr(views, "heading", False) is None:
            views = replace(views, heading=self.state[:, self.theta])
        return views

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
               else self.controller.compute(net, views, nominal=nominal))
        self.ctime[k] = took = time.perf_counter() - t0
        self.spent["control"] += took
        out = checked_output(out, net, self.controller)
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
            t0 = time.perf_counter()
            self.faults.apply(k, t, self.factor[k])
            st = self.model.step(state, out.u, self.dt, self.factor[k])
            self.spent["stepper"] += time.perf_counter() - t0
            self.state = st.state
            self.velocities[k] = st.velocity
            self.inputs[k] = st.inputs
            self.limited[k] = st.limited
        self.k = k + 1
        return out

    def record(self) -> Record:
        """The samples recorded so far (all of them once :attr:`done`)."""
        k = self.k
        if k == len(self.t):
            return Record(self.t, self.positions, self.commands, self.velocities, self.modes,
                           self.alpha, self.gvals, self.factor, self.states, self.inputs,
                           self.limited, self.ctime, self.info, dict(self.spent))
        return Record(self.t[:k].copy(), self.positions[:k].copy(), self.commands[:k].copy(),
                       self.velocities[:k].copy(), self.modes[:k].copy(),
                       self.alpha[:k].copy(), self.gvals[:k].copy(), self.factor[:k].copy(),
                       self.states[:k].copy(), self.inputs[:k].copy(),
                       self.limited[:k].copy(), self.ctime[:k].copy(),
                       {key: a[:k].copy() for key, a in self.info.items()}, dict(self.spent))


def step_loop(net: Network, model: RobotModel, sensor: Any, controller: Controller,
               state: FloatArray, dt: float, steps: int, faults: FaultPlan,
               exact: bool | NDArray[np.bool_], bar: Any = None) -> Record:
    """Sample and hold for ``steps`` periods of ``dt`` [s] from ``state``: the recording."""
    stepper = Stepper(net, model, sensor, controller, state, dt, steps, faults, exact)
    while not stepper.done:
        stepper.act(stepper.observe())
        if bar is not None:
            bar.update(1)
    return stepper.record()
