"""Many runs stepped together by the caller, each on its own clock and reset on its own.

:class:`VectorStepper` is the batch simulator (:func:`~qpformation.simulate_batch`)
turned into a step-by-step engine: the runs' networks are joined into one
(:meth:`~qpformation.Network.union`), one ``controller.compute`` and one robot-model
step serve them all, and each run keeps its own sample index, so that one can be
started again (:meth:`VectorStepper.reset`) while the others go on. It records
nothing: what a caller needs of a step it reads from the step's output and the
positions. The vectorised environment of :mod:`qpformation.envs` runs on it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..controllers.base import Controller, ControlOutput, checked_output
from ..errors import BatchError, InvalidInputError, InvalidTypeError
from ..model import guards
from ..model.faults import touches_sensing
from ..model.network import Network
from ..model.scenario import Scenario
from ..model.sensing import PerfectSensing
from ..model.views import Views
from .batch import concat_views
from .run import scenario_sensor
from .sensors import check_seed, make_sensor
from .stepped import GivenCommands
from .stepper import FaultPlan

__all__ = ["VectorStepper"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def _shared_sensing(scenario: Scenario) -> bool:
    """Whether a run's views are the true positions with nothing held between samples."""
    sensing = scenario.sensing
    return ((sensing is None or type(sensing) is PerfectSensing)
            and not any(touches_sensing(f) for f in scenario.faults))


class VectorStepper:
    """``M`` runs stepped as one team: one controller call and one model step per period.

    Run ``j`` has its own sample index ``k[j]`` (time ``k[j]·dt``), its own faults
    (acting on its own clock) and its own sensor; :meth:`reset` starts any subset of
    the runs again at ``t = 0`` while the others keep going. With perfect sensing and
    no fault that touches sensing (every run), one sensor serves the union; otherwise
    each run's own sensor is observed at its own time and the views are
    concatenated. A controller that keeps state between steps other than its
    network (the ``exact`` QP filter and the closed-form law keep none) would carry
    it across a run's reset; the environments build their own.

    Parameters
    ----------
    scenarios : sequence of Scenario
        The runs (the same scenario may appear many times); they must share a
        control period and an (equal) robot model.
    controller : Controller, optional
        Called on the union with each step's commands as ``nominal``; None: the
        commands are applied as given (:class:`~qpformation.sim.stepped.GivenCommands`).
    seeds : sequence of int, optional
        Sensing seed of each run (default 0).

    Attributes
    ----------
    network : Network
        The union of the runs' networks (run ``j``'s robots on rows
        ``row0[j]:row0[j + 1]``, its edges on columns ``edge0[j]:edge0[j + 1]``).
    row0, edge0 : ndarray of int (M + 1,)
    run_of_row : ndarray of int (N,)
        The run of each row of the union.
    k : ndarray of int (M,)
        Each run's sample index.
    steps : ndarray of int (M,)
        Each run's number of control periods (``scenario.steps``).
    state : ndarray (N, s)
        The robots' states.
    """

    def __init__(self, scenarios: Sequence[Scenario], controller: Controller | None = None,
                 seeds: Sequence[int] | None = None):
        scs = list(scenarios)
        if not scs:
            raise InvalidInputError("VectorStepper: give at least one scenario")
        for j, sc in enumerate(scs):
            if not isinstance(sc, Scenario):
                raise InvalidTypeError(f"VectorStepper: scenarios[{j}] is a "
                                       f"{type(sc).__name__}, not a Scenario")
        first = scs[0]
        for j, sc in enumerate(scs[1:], 1):
            if sc.dt != first.dt:
                raise BatchError(f"VectorStepper: scenarios[{j}] has dt = {sc.dt} s, "
                                 f"scenarios[0] {first.dt} s; runs stepped together share "
                                 "one control period")
            if type(sc.robot) is not type(first.robot) or sc.robot != first.robot:
                raise BatchError(f"VectorStepper: scenarios[{j}] has robot model "
                                 f"{sc.robot!r}, scenarios[0] {first.robot!r}; runs stepped "
                                 "together share one robot model")
        if controller is not None and not isinstance(controller, Controller):
            raise InvalidTypeError(f"VectorStepper takes a controller or None, got "
                                   f"{controller!r}")
        self.seeds = [0] * len(scs) if seeds is None else [int(s) for s in seeds]
        if len(self.seeds) != len(scs):
            raise InvalidInputError(f"VectorStepper: {len(self.seeds)} seeds for "
                                    f"{len(scs)} scenarios")
        for s in self.seeds:
            check_seed(s, first.dt)
        self.scenarios = scs
        self.dt = float(first.dt)
        self.model = first.robot
        nets = [sc.network for sc in scs]
        self.network = (nets[0] if len(nets) == 1
                        else Network.union(nets, [str(j) for j in range(len(nets))]))
        self.row0 = np.concatenate([[0], np.cumsum([p.n for p in nets])]).astype(np.intp)
        self.edge0 = np.concatenate([[0], np.cumsum([p.m for p in nets])]).astype(np.intp)
        self.run_of_row = np.repeat(np.arange(len(scs), dtype=np.intp), [p.n for p in nets])
        self.steps = np.array([sc.steps for sc in scs], dtype=np.intp)
        self.controller: Any = controller if controller is not None else GivenCommands()
        self.controller.reset(self.network, self.dt)
        self._initial = np.concatenate([
            self.model.initial_state(sc.initial_positions(), sc.initial_headings())
            for sc in scs])
        self.state = self._initial.copy()
        self.k = np.zeros(len(scs), dtype=np.intp)
        self.faults = FaultPlan([(f, int(self.row0[j]) + sc.network.index(f.robot))
                                 for j, sc in enumerate(scs) for f in sc.faults], self.dt)
        self._shared = all(_shared_sensing(sc) for sc in scs)
        self._sensor: Any = make_sensor(None, self.network, self.dt) if self._shared else None
        self._sensors: list[Any] = ([] if self._shared else
                                    [scenario_sensor(sc, s) for sc, s in zip(scs, self.seeds)])
        self._fresh = np.ones(len(scs), dtype=bool)

    @property
    def runs(self) -> int:
        """Number of runs ``M``."""
        return len(self.scenarios)

    @property
    def positions(self) -> FloatArray:
        """True reference-point positions (N, 2) [m] at each run's current sample."""
        return self.state[:, :2].copy()

    def reset(self, which: NDArray[np.bool_] | None = None,
              seeds: Sequence[int] | None = None) -> None:
        """Start the runs ``which`` (M,) (default: all) again at ``t = 0``.

        Their robots go back to their initial states and their faults to the start
        of their clock; each gets a fresh sensor, seeded with its entry of ``seeds``
        (one per run reset; default: its seed as given).
        """
        mask = np.ones(self.runs, dtype=bool) if which is None else np.asarray(which, bool)
        runs = np.flatnonzero(mask)
        if seeds is not None:
            seeds = [int(s) for s in seeds]
            if len(seeds) != len(runs):
                raise InvalidInputError(f"VectorStepper.reset: {len(seeds)} seeds for "
                                        f"{len(runs)} runs reset")
            for j, s in zip(runs, seeds):
                check_seed(s, self.dt)
                self.seeds[j] = s
        rows = mask[self.run_of_row]
        self.state[rows] = self._initial[rows]
        self.k[runs] = 0
        self._fresh |= mask
        if not self._shared:
            for j in runs:
                self._sensors[j] = scenario_sensor(self.scenarios[j], self.seeds[j])

    def observe(self) -> Views:
        """The union's views at every run's current sample (call once per sample).

        ``Views.t`` is run 0's time; each run's sensor sees its own.
        """
        q = self.state[:, :2]
        t = float(self.k[0]) * self.dt
        if self._shared:
            views = self._sensor.observe(t, q)
            if self._fresh.any():                  # a fresh sensor estimates no velocity
                views = _still(views, self.network, self._fresh[self.run_of_row],
                               self._fresh[self.run_of_row[self.network.source]])
        else:
            views = concat_views(_flagged([s.observe(float(self.k[j]) * self.dt,
                                                     q[self.row0[j]:self.row0[j + 1]])
                                           for j, s in enumerate(self._sensors)]),
                                 list(range(self.runs)), t=t)
        self._fresh[:] = False
        return views

    def act(self, views: Views, commands: FloatArray | None = None) -> ControlOutput:
        """One control period for every run from ``views``: the controller's output.

        ``commands`` (N, 2) [m/s] are the controller's ``nominal`` (None: its own
        law). Every run's sample index advances by one.
        """
        net = self.network
        out = (self.controller.compute(net, views) if commands is None
               else self.controller.compute(net, views, nominal=commands))
        out = checked_output(out, net, self.controller)
        guards.check_step(net, views.t, out.u, self.state[:, :2])
        factor = np.ones(net.n)
        self.faults.apply_clocks(self.k[self.run_of_row], factor)
        self.state = self.model.step(self.state, out.u, self.dt, factor).state
        self.k += 1
        return out


def _still(views: Views, net: Network, rows: NDArray[np.bool_], edges: NDArray[np.bool_]
           ) -> Views:
    """``views`` with zero velocity estimates on the rows and edges of fresh runs."""
    lv = views.leader_velocity
    sv = views.source_velocity
    if lv is not None:
        lv = np.where(rows[:, None], 0.0, lv)
    if sv is not None:
        sv = np.where(edges[:, None], 0.0, sv)
    return replace(views, leader_velocity=lv, source_velocity=sv)


_FLAGS = ("leader_seen", "source_seen", "target_seen")


def _flagged(parts: list[Views]) -> list[Views]:
    """Each run's views, with "every view fresh" flags where its sensor gives none.

    Only where another run's sensor gives some (a perfect sensor beside one that
    honours sensing faults), so that the views can be joined.
    """
    for name in _FLAGS:
        if any(getattr(p, name) is not None for p in parts):
            fresh: dict[str, Any] = {}
            out = []
            for p in parts:
                if getattr(p, name) is None:
                    fresh[name] = np.ones(len(p.own) if name == "leader_seen"
                                          else len(p.source), dtype=bool)
                    p = replace(p, **fresh)
                out.append(p)
            parts = out
    return parts
