"""The one simulator every controller runs on, and its result.

Sample-and-hold: at ``t_k = k·dt`` the sensors produce every robot's views, the
controller computes the team's commands from them, and the robot model holds them
for one period, with its limits and the faults in force. Runs are deterministic
(sensing noise, if any, is drawn from ``seed``).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import checked_arguments, flag
from .._version import __version__
from ..controllers.base import Controller
from ..errors import InvalidTypeError
from ..model.scenario import Scenario
from .result import SimResult, controller_meta
from .sensors import make_sensor
from .stepper import FaultPlan, Record, Stepper

__all__ = ["simulate"]

FloatArray = NDArray[np.float64]






def progress_bar(controller: Controller, total: int) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=f"{getattr(controller, 'name', 'controller')}", unit="step")


def scenario_sensor(scenario: Scenario, seed: int) -> Any:
    """A fresh sensor for one run of ``scenario`` seeded with ``seed``."""
    return make_sensor(scenario.sensing, scenario.network, scenario.dt, seed, scenario.faults)


def make_result(scenario: Scenario, controller: Controller, seed: int, rec: Record,
            timing: dict[str, Any]) -> SimResult:
    """The run's :class:`SimResult` from its recording (``rec``: this team's rows only)."""
    net = scenario.network
    model = scenario.robot
    meta = {
        "version": __version__, "dt": scenario.dt, "duration": scenario.duration,
        "scenario": scenario.to_dict(), "controller": controller_meta(controller),
        "lead": net.lead, "leader": net.leader.tolist(), "offset": net.offset.tolist(),
        "goal": net.goal.tolist(), "source": net.source.tolist(),
        "target": net.target.tolist(), "is_range": [type(c).__name__ == "RangeConstraint"
                                                    for c in net.constraints],
        "state_names": list(model.state_names), "input_names": list(model.input_names),
        "seed": seed,
        "timing": timing,
    }
    if len(net.leads) > 1:                                    # several formation trees
        meta["leads"] = net.leads.tolist()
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


def start_run(scenario: Scenario, controller: Controller, seed: int) -> Stepper:
    """A fresh run of ``scenario``: its sensor, faults and initial state, at sample 0."""
    net = scenario.network
    sensor = scenario_sensor(scenario, seed)
    controller.reset(net, scenario.dt)
    model = scenario.robot
    state = model.initial_state(scenario.initial_positions(), scenario.initial_headings())
    plan = FaultPlan([(f, net.index(f.robot)) for f in scenario.faults], scenario.dt)
    # record the true g unless the sensor promises its views are the true positions
    exact = bool(getattr(sensor, "exact", False))
    return Stepper(net, model, sensor, controller, state, scenario.dt, scenario.steps, plan,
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
        ``meta["timing"]`` holds the wall times [s] of the set-up (``"setup"``), of
        the step loop (``"loop"``) and of three phases of the loop: the sensor
        (``"sensing"``), ``controller.compute`` (``"control"``) and the faults and
        robot model (``"stepper"``); the rest of the loop is the recording.

    See Also
    --------
    simulate_batch : many scenarios stepped together, each with this result.

    Examples
    --------
    >>> import qpformation as qf
    >>> result = qf.simulate(qf.scenarios.paper_line(duration=5.0), qf.ClosedFormSwitching())
    >>> round(qf.metrics.summary(result)["max_distance"], 3)     # largest edge distance [m]
    1.199
    """
    if not isinstance(scenario, Scenario):
        raise InvalidTypeError(f"simulate() takes a Scenario, got {type(scenario).__name__}")
    if not isinstance(controller, Controller):
        raise InvalidTypeError(f"simulate() takes a controller, got {controller!r}")
    flag(progress, "simulate: progress")
    t_setup = time.perf_counter()
    stepper = start_run(scenario, controller, seed)
    t_loop = time.perf_counter()
    bar = progress_bar(controller, scenario.steps + 1) if progress else None
    try:
        while not stepper.done:
            stepper.act(stepper.observe())
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    t_done = time.perf_counter()
    rec = stepper.record()
    return make_result(scenario, controller, seed, rec,
                       {"setup": t_loop - t_setup, "loop": t_done - t_loop, **rec.spent})
