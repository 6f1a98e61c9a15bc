"""The simulator one step at a time: commands in, the robots' views out.

:class:`FormationEnv` runs the same sample-and-hold as :func:`~qpformation.simulate`
(the same step, sensors and faults), but hands each sample's views to the caller
and takes that sample's commands from it: a learned policy, a planner or a joystick
drives the team, with or without a controller that filters its commands (the QP
safety filter as a shield). It is the low-level stepper, in the simulator's own
terms (:class:`~qpformation.Views` in, a :class:`~qpformation.SimResult` out); the
Gymnasium and PettingZoo environments of :mod:`qpformation.envs` wrap it with
spaces, rewards, costs and rendering.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validate import checked_arguments, real_array
from ..controllers.base import Controller, ControlOutput
from ..errors import InvalidInputError, InvalidTypeError, ResetNeededError, RunEndedError
from ..laws import team_terms
from ..model import guards
from ..model.network import Network
from ..model.scenario import Scenario
from ..model.views import Views
from .result import SimResult
from .run import make_result, start_run
from .stepper import Stepper

__all__ = ["FormationEnv", "GivenCommands"]

FloatArray = NDArray[np.float64]


class GivenCommands:
    """The controller of a run stepped without one: the commands as given, unfiltered.

    Modes and constraint values are those of the views (as every controller
    reports them); ``α`` is NaN.
    """

    name = "commands"

    def reset(self, network: Network, dt: float) -> None:
        """Nothing to prepare."""

    def compute(self, network: Network, views: Views, nominal: Any = None) -> ControlOutput:
        """The given commands (n, 2) [m/s]; zero without them (the last sample)."""
        terms = team_terms(network, views, 1.0)
        u = np.zeros((network.n, 2)) if nominal is None else np.array(nominal, dtype=float)
        return ControlOutput(u, terms.modes, np.full(network.n, np.nan), terms.g,
                             terms.active)


@checked_arguments
class FormationEnv:
    """A scenario stepped by the caller: ``reset()``, then ``step(commands)`` per period.

    The low-level stepper: views in the simulator's terms, no spaces, rewards or
    rendering. For a Gymnasium environment (``reset() -> (obs, info)``, ``step() ->
    (obs, reward, terminated, truncated, info)``, spaces, a cost, ``render()``) use
    ``qpformation.envs.make("formation-v0", scenario=...)``, which wraps this class.

    Each :meth:`step` is one control period ``dt`` [s]: the commands of the current
    sample ``t_k`` are computed (the controller's own, or the caller's, filtered by
    the controller if it takes a nominal), held for one period with the robot
    model's limits and the faults in force, and the views of ``t_k+1`` returned.
    After ``scenario.steps`` steps the run is at ``t = duration`` and ends; its last
    sample records the controller's own commands there, never applied (as
    :func:`~qpformation.simulate` does; zero without a controller). Stepping with
    ``commands=None`` to the end gives :meth:`result` equal to
    ``simulate(scenario, controller, seed=seed)``, all but the wall-clock
    ``control_time`` and ``meta["timing"]``.

    Parameters
    ----------
    scenario : Scenario
        The team, its faults and its sensing (as in :func:`~qpformation.simulate`).
    controller : Controller, optional
        With a controller whose ``compute`` takes a ``nominal`` keyword (the
        :class:`~qpformation.QPSafetyFilter`), commands given to :meth:`step` are
        its nominal for that step; a controller that takes none runs only on its
        own commands. None: the commands given are applied as they are.
    seed : int
        Seed of the sensing process (unused with perfect sensing).

    Attributes
    ----------
    scenario : Scenario
    controller : Controller or None
    seed : int

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> env = qf.FormationEnv(qf.scenarios.paper_line(duration=1.0), qf.QPSafetyFilter())
    >>> views = env.reset()
    >>> while not env.done:
    ...     views, info = env.step(np.zeros((3, 2)))      # commands to filter [m/s]
    >>> env.result().positions.shape
    (21, 3, 2)
    """

    def __init__(self, scenario: Scenario, controller: Controller | None = None,
                 seed: int = 0):
        if not isinstance(scenario, Scenario):
            raise InvalidTypeError(f"FormationEnv takes a Scenario, got "
                                   f"{type(scenario).__name__}")
        if controller is not None and not isinstance(controller, Controller):
            raise InvalidTypeError(f"FormationEnv takes a controller or None, got "
                                   f"{controller!r}")
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
            raise InvalidTypeError(f"FormationEnv.seed must be an integer, got {seed!r}")
        self.scenario = scenario
        self.controller = controller
        self.seed = int(seed)
        self._law: Any = controller if controller is not None else GivenCommands()
        self._stepper: Stepper | None = None
        self._views: Views | None = None
        self._setup = 0.0
        self._loop = 0.0

    # -- state ------------------------------------------------------------------------
    @property
    def network(self) -> Network:
        """The compiled team."""
        return self.scenario.network

    @property
    def robots(self) -> tuple[str, ...]:
        """Robot names, the rows of commands and views."""
        return self.scenario.network.robots

    @property
    def k(self) -> int:
        """Steps taken since :meth:`reset` (the current sample's index)."""
        return min(self._running().k, self.scenario.steps)

    @property
    def t(self) -> float:
        """Time of the current sample [s]."""
        return self.k * self.scenario.dt

    @property
    def done(self) -> bool:
        """Whether the run has reached ``t = duration``."""
        return self._running().done

    @property
    def views(self) -> Views:
        """The robots' views at the current sample."""
        self._running()
        assert self._views is not None
        return self._views

    @property
    def positions(self) -> FloatArray:
        """True reference-point positions (n, 2) [m] at the current sample."""
        return self._running().state[:, :2].copy()

    @property
    def headings(self) -> FloatArray | None:
        """Headings (n,) [rad] at the current sample, or None for a model without one."""
        names = list(self.scenario.robot.state_names)
        if "theta" not in names:
            return None
        return self._running().state[:, names.index("theta")].copy()

    def state(self) -> FloatArray:
        """The robots' full states (n, s) at the current sample (``robot.state_names``)."""
        return self._running().state.copy()

    def _running(self) -> Stepper:
        if self._stepper is None:
            raise ResetNeededError("FormationEnv: call reset() before stepping or reading "
                                   "the run")
        return self._stepper

    # -- the run ----------------------------------------------------------------------
    @checked_arguments
    def reset(self, seed: int | None = None) -> Views:
        """Start the run again at ``t = 0``: fresh sensor, faults and controller state.

        Parameters
        ----------
        seed : int, optional
            A new sensing seed (default: the one given, so a reset repeats the run).

        Returns
        -------
        Views
            The robots' views at ``t = 0``.
        """
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
                raise InvalidTypeError(f"FormationEnv.reset: seed must be an integer, "
                                       f"got {seed!r}")
            self.seed = int(seed)
        t0 = time.perf_counter()
        self._stepper = start_run(self.scenario, self._law, self.seed)
        self._views = self._stepper.observe()
        self._setup = time.perf_counter() - t0
        self._loop = 0.0
        return self._views

    @checked_arguments
    def step(self, commands: Any = None) -> tuple[Views, dict[str, Any]]:
        """One control period from the current sample.

        Parameters
        ----------
        commands : array (n, 2) or mapping of robot name to (vx, vy), optional
            Reference-point velocity commands [m/s], rows in :attr:`robots` order
            (a mapping names every robot). None: the controller's own.

        Returns
        -------
        views : Views
            The robots' views at the next sample.
        info : dict
            ``"t"``: time of the sample stepped from [s]; ``"output"``: the
            controller's :class:`~qpformation.ControlOutput` there (``u``: the
            commands held); ``"velocity"`` (n, 2): the velocities applied [m/s];
            ``"positions"`` (n, 2): true positions at the next sample [m];
            ``"constraint_values"`` (m,): true ``g`` there; ``"done"``: whether the
            run has ended.

        Raises
        ------
        RunEndedError
            The run has reached its duration (call :meth:`reset`).
        QPFormationError
            Commands of the wrong shape or type, a mapping that names an unknown
            robot or misses one, commands without a controller's own to fall back
            on, commands for a controller that takes no nominal;
            :class:`~qpformation.NonFiniteError` for a NaN or infinite command,
            naming the robot and the time.
        """
        st = self._running()
        if st.done:
            raise RunEndedError(f"FormationEnv.step: the run ended at t = "
                                f"{self.scenario.duration:g} s after {self.scenario.steps} "
                                "steps; call reset() to start again")
        assert self._views is not None
        t = float(st.t[st.k])
        nominal = self._commands(commands, t)
        t0 = time.perf_counter()
        k = st.k
        out = st.act(self._views, nominal)
        if st.k == self.scenario.steps:                # the last sample: record it too
            self._views = st.observe()
            st.act(self._views)
        else:
            self._views = st.observe()
        self._loop += time.perf_counter() - t0
        q = st.state[:, :2].copy()
        return self._views, {"t": t, "output": out, "velocity": st.velocities[k].copy(),
                             "positions": q,
                             "constraint_values": self.network.constraint_values(q),
                             "done": st.done}

    def _commands(self, commands: Any, t: float) -> FloatArray | None:
        """The caller's commands (n, 2) [m/s], checked, or None for the controller's own."""
        net = self.network
        if commands is None:
            if self.controller is None:
                raise InvalidInputError("FormationEnv.step: there is no controller to give "
                                        "commands; pass commands (n, 2) [m/s]")
            return None
        if isinstance(commands, Mapping):
            extra = [r for r in commands if r not in net]
            if extra:
                raise InvalidInputError(f"FormationEnv.step: commands name unknown robot "
                                        f"{extra[0]!r}; robots are {list(net.robots)}")
            missing = [r for r in net.robots if r not in commands]
            if missing:
                raise InvalidInputError(f"FormationEnv.step: commands have none for robot "
                                        f"{missing[0]!r}; give every robot's")
            u = np.array([real_array(commands[r], f"FormationEnv.step: the command of robot "
                                                  f"{r!r}", (2,), verb="got", finite=False)
                          for r in net.robots])
        else:
            u = real_array(commands, f"FormationEnv.step: commands (one row per robot of "
                                     f"{list(net.robots)})", (net.n, 2), verb="got", finite=False)
        guards.check_finite(u, net.robots, t, "command", "m/s",
                            cause=" (given to FormationEnv.step)")
        return u

    @checked_arguments
    def result(self) -> SimResult:
        """The run so far: every sample whose commands are computed (all at the end).

        ``meta["timing"]`` holds the wall times [s] of :meth:`reset` (``"setup"``) and
        of the steps (``"loop"``).
        """
        st = self._running()
        return make_result(self.scenario, self._law, self.seed, st.record(),
                       {"setup": self._setup, "loop": self._loop})

    def __repr__(self) -> str:
        name = getattr(self.controller, "name", None)
        return (f"FormationEnv({self.scenario.name!r}, controller={name!r}, seed={self.seed}, "
                f"t={self.t if self._stepper is not None else 0.0:g})")
