"""The controller protocol, the local views it sees, and one decentralised step.

A controller never sees the team's positions: it sees :class:`Views`, one row per
robot (its own position, its view of its leader) and one row per constraint edge
(the target's view of the source). Row ``i`` of the output depends only on robot
``i``'s rows, which makes every controller decentralised by construction.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import InvalidInputError, InvalidTypeError
from ..model.modes import Mode
from ..model.network import Network
from ..model.scenario import Scenario
from ..model.views import Views, perfect_views
from ..qp.status import QPStatus

__all__ = ["ControlOutput", "Controller", "checked_output", "control_step", "refuse_collisions",
           "refuse_nominal", "step_info"]

FloatArray = NDArray[np.float64]




@v.checked_arguments
@dataclass(frozen=True)
class ControlOutput:
    """One control step of the whole team.

    Attributes
    ----------
    u : ndarray (n, 2)
        Commanded reference-point velocity [m/s], before the robot's limits.
    modes : ndarray of int8 (n,)
        :class:`~qpformation.Mode` of each robot.
    alpha : ndarray (n,)
        ``α`` of eq. 5 for CRITICAL robots (NaN otherwise) [dimensionless].
    g : ndarray (m,)
        Constraint values as the targets see them.
    active : ndarray of bool (m,)
        ``g >= δ``.
    info : dict of str to ndarray (n,)
        Per-robot facts of the controller (solver status, relaxation, ...).

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.controllers import control_step
    >>> out = control_step(qf.scenarios.paper_line(), qf.ClosedFormSwitching(),
    ...                    np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.45]]))
    >>> [qf.Mode(m).name for m in out.modes], out.u.shape
    (['SAFE', 'CRITICAL', 'SAFE'], (3, 2))
    """

    u: FloatArray
    modes: NDArray[np.int8]
    alpha: FloatArray
    g: FloatArray
    active: NDArray[np.bool_]
    info: dict[str, NDArray[Any]] = field(default_factory=dict)


@runtime_checkable
class Controller(Protocol):
    """A team controller: one decentralised law evaluated for every robot at once.

    The simulator calls ``reset(network, dt)`` before a run and ``compute(network,
    views)`` at every sample; a step-by-step run given commands
    (:class:`~qpformation.FormationEnv`) passes them as ``nominal=`` (n, 2) [m/s], the
    command to filter at that step. A controller that cannot filter a nominal raises
    :class:`~qpformation.InvalidInputError` when given one (:func:`refuse_nominal`).

    Examples
    --------
    >>> import qpformation as qf
    >>> from qpformation.controllers import Controller
    >>> all(isinstance(c, Controller) for c in (qf.ClosedFormSwitching(), qf.QPSafetyFilter()))
    True
    """

    name: str

    def reset(self, network: Network, dt: float) -> None:
        """Prepare for a run on ``network`` with control period ``dt`` [s]."""
        ...

    def compute(self, network: Network, views: Views, nominal: Any = None) -> ControlOutput:
        """The team's commands from the robots' local views (``nominal``: see the class)."""
        ...


def refuse_nominal(controller: Any, nominal: Any) -> None:
    """Raise, naming the controller, if ``nominal`` is given to one that filters none."""
    if nominal is not None:
        name = getattr(controller, "name", type(controller).__name__)
        raise InvalidInputError(
            f"controller {name!r} ({type(controller).__name__}) takes no nominal: it computes "
            "its own commands; step it with commands=None, or use QPSafetyFilter to filter "
            "your commands")


def refuse_collisions(controller: Any, network: Network) -> None:
    """Raise, naming the controller, if it is reset on a network with ``Collisions``.

    A scenario's :class:`~qpformation.Collisions` are kept by
    ``QPSafetyFilter(safety="sampled")`` (and ORCA's own avoidance); a controller
    that would silently leave them unkept refuses them.
    """
    if network.collisions is not None:
        name = getattr(controller, "name", type(controller).__name__)
        raise InvalidInputError(
            f"controller {name!r} ({type(controller).__name__}) does not keep the scenario's "
            "Collisions (every pair of robots apart): use QPSafetyFilter(safety='sampled') "
            "or the orca controller, or give the pairs as CollisionConstraint edges")


def _check_array(a: Any, shape: tuple[int, ...], what: str, names: tuple[str, ...]
                 ) -> FloatArray:
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError):
        raise InvalidTypeError(f"{what} must be an array of numbers of shape {shape}") from None
    if arr.shape != shape:
        raise InvalidInputError(f"{what} must have shape {shape}, got {arr.shape}")
    bad = ~np.isfinite(arr).reshape(len(arr), -1).all(axis=1)
    if bad.any():
        r = names[int(np.flatnonzero(bad)[0])]
        raise InvalidInputError(f"{what} of robot {r!r} is not finite: {arr[bad][0].tolist()}")
    return arr


@v.checked_arguments
def control_step(scenario: Scenario, controller: Controller, positions: Any,
                 t: float = 0.0, velocities: Any = None, headings: Any = None
                 ) -> ControlOutput:
    """One decentralised control step from true positions, with perfect sensing.

    Parameters
    ----------
    scenario : Scenario
    controller : Controller
    positions : array (n, 2) or mapping of robot name to (x, y)
        Reference-point positions [m], rows in ``scenario.robots`` order.
    t : float
        Time [s].
    velocities : array (n, 2), optional
        True velocities [m/s], for feedforward / neighbour-motion estimates.
    headings : array (n,), optional
        Headings [rad] of robots that turn (default: the scenario's initial headings
        where its model has one).

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.controllers import control_step
    >>> out = control_step(qf.scenarios.paper_line(), qf.QPSafetyFilter(),
    ...                    np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.45]]))
    >>> out.g.round(3).tolist()
    [-1.56, -0.458]
    """
    if not isinstance(scenario, Scenario):
        raise InvalidTypeError(f"control_step() takes a Scenario, got {type(scenario).__name__}")
    if not isinstance(controller, Controller):
        raise InvalidTypeError(f"control_step() takes a controller, got {controller!r}")
    net = scenario.network
    if isinstance(positions, Mapping):
        missing = [r for r in net.robots if r not in positions]
        extra = [r for r in positions if r not in net]
        if missing or extra:
            what = (f"has no position for robot {missing[0]!r}" if missing
                    else f"names unknown robot {extra[0]!r}")
            raise InvalidInputError(f"positions {what}; robots are {list(net.robots)}")
        positions = [positions[r] for r in net.robots]
    q = _check_array(positions, (net.n, 2), "positions", net.robots)
    vel = None if velocities is None else _check_array(velocities, (net.n, 2), "velocities",
                                                       net.robots)
    v.real(t, "t")
    heads = None
    if headings is not None:
        heads = _check_array(headings, (net.n,), "headings", net.robots)
    elif "theta" in scenario.robot.state_names:
        heads = scenario.initial_headings()
    controller.reset(net, scenario.dt)
    return controller.compute(net, perfect_views(net, q, t, vel, heads))


_RELAXED = (int(QPStatus.RELAXED_POSITIVITY), int(QPStatus.RELAXED_RATES))
_STOPPED = int(QPStatus.STOPPED)


def step_info(status: NDArray[np.int8], rows: NDArray[Any], solve_time: FloatArray,
              deviation: FloatArray, scale: FloatArray | None = None) -> dict[str, NDArray[Any]]:
    """The per-robot facts (n,) of a QP controller's step: its ``ControlOutput.info``.

    ``status`` (:class:`~qpformation.qp.QPStatus`), ``relaxed`` and ``stopped`` (bool,
    from the status), ``rows`` (rows of the robot's QP, int16), ``solve_time`` [s],
    ``deviation`` (``‖sat(u) − sat(u_nom)‖²`` [m²/s²], the price of safety of the robot's
    motion, :func:`~qpformation.laws.motion_deviation`) and, with the sampled condition,
    ``scale`` (the scale-back factor).
    """
    info: dict[str, NDArray[Any]] = {
        "status": status, "relaxed": (status == _RELAXED[0]) | (status == _RELAXED[1]),
        "stopped": status == _STOPPED, "rows": np.asarray(rows).astype(np.int16, copy=False),
        "solve_time": solve_time, "deviation": deviation}
    if scale is not None:
        info["scale"] = scale
    return info


def checked_output(out: Any, network: Network, controller: Any) -> ControlOutput:
    """A controller's step, checked where the simulator takes it (any controller, a user's too).

    ``out`` must be a :class:`ControlOutput` whose ``u`` is real numbers of shape
    (n, 2) [m/s] (a NaN or infinity is named, with the time, by the simulator's own
    guard), whose ``modes`` are :class:`~qpformation.Mode` values (n,), and whose
    ``alpha`` and ``g`` have their documented shapes (n,) and (m,). What the built-in
    controllers return passes on attribute tests alone.

    Raises
    ------
    InvalidTypeError
        ``out`` is not a ``ControlOutput``, or a field holds other than numbers.
    InvalidInputError
        A field has the wrong shape, or a mode is not a ``Mode``.
    """
    name = getattr(controller, "name", type(controller).__name__)
    if not isinstance(out, ControlOutput):
        raise InvalidTypeError(f"controller {name!r}: compute returned {out!r:.80}; it must "
                               "return a ControlOutput")
    who = f"controller {name!r}: its"
    n, m = network.n, network.m
    u = out.u
    modes: NDArray[Any] = out.modes
    if not (type(u) is np.ndarray and u.dtype == np.float64 and u.shape == (n, 2)):
        u = v.real_array(u, f"{who} ControlOutput.u", (n, 2), verb="got",
                         finite=False)
    if not (type(modes) is np.ndarray and modes.dtype.kind in "iu" and modes.shape == (n,)):
        modes = v.real_array(modes, f"{who} ControlOutput.modes", (n,), verb="got")
    if n and (modes.min() < Mode.SAFE or modes.max() > Mode.UNSAFE
              or (modes.dtype.kind == "f" and not (modes == np.round(modes)).all())):
        bad = modes[(modes < Mode.SAFE) | (modes > Mode.UNSAFE) | (modes != np.round(modes))]
        raise InvalidInputError(f"{who} ControlOutput.modes holds {bad[0]}, not a Mode "
                                f"({', '.join(f'{x.value} ({x.name})' for x in Mode)})")
    for attr, shape in (("alpha", (n,)), ("g", (m,))):
        a = getattr(out, attr)
        if not (type(a) is np.ndarray and a.shape == shape and a.dtype.kind == "f"):
            v.real_array(a, f"{who} ControlOutput.{attr}", shape, verb="got", finite=False)
    if u is out.u and modes is out.modes:
        return out
    return ControlOutput(u, modes.astype(np.int8), out.alpha, out.g, out.active, out.info)
