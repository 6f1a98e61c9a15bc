"""What the environments read off the simulator: observations, rewards, costs and ends.

One :class:`Task` serves the Gymnasium environment (one run), its vectorised form (``M``
runs joined into one network) and the PettingZoo environment (one run, a row per
agent), so that the three observe, reward and cost alike, bit for bit.

**Observation** of robot ``i`` (one row, ``6 + 3K`` numbers, float64), in the world
frame (``frame="world"``) or relative to the robot (``frame="relative"``):

======================  ================================  ==============================
columns                 ``"world"``                        ``"relative"``
======================  ================================  ==============================
0–1                     own position [m]                   own position − its goal [m]
2–3                     set-point: view of its leader      set-point − own position [m]
                        + offset (the lead: its goal) [m]
4–5                     view of its leader (the lead:      view of its leader − own [m]
                        itself) [m]
6 + 3j … 7 + 3j         view of neighbour ``j`` [m]        view of neighbour ``j`` − own
8 + 3j                  1 if slot ``j`` holds a neighbour  the same
                        seen, else 0
======================  ================================  ==============================

``K`` is the most constraint edges any robot has; robot ``i``'s slots hold, in edge
order, its view of the source of each constraint it is the target of, then its view of
the target of each it is the source of; unused slots are zeros. "Its goal" is its
team's (the lead's) goal. Every entry lies in a box computed from the scenario: the
start positions and goal, grown by ``max_speed × duration`` (no robot gets farther),
the largest offset and 1 m; relative entries in ``±`` the box's size. Noisy views can
fall outside: they are clipped to it.

**Reward** (default, per run and step): the lead's progress to its goal minus the
period times the team's mean formation error,
``‖q_ℓ(t_k) − q_g‖ − ‖q_ℓ(t_k+1) − q_g‖ − dt·mean_i ‖q_i − q_l(i) − o_i‖`` [m] (the lead's
own error is 0), the mean of the PettingZoo agents' :func:`~.pettingzoo_.default_reward`.

**Cost**: the number of constraint edges violated (true ``g > 0``) at the sample
reached; per agent, the violated edges it is one of the robots of.

**Ends**: terminated when the lead is within ``goal_tolerance`` [m] of its goal;
truncated at the scenario's duration.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..analysis.frames import TeamFrame, TeamWindow
from ..controllers.qp_filter import QPSafetyFilter
from ..errors import InvalidInputError, InvalidTypeError, QPFormationError
from ..laws import team_terms
from ..model import guards, library
from ..model.network import Network
from ..model.scenario import Scenario
from ..model.views import Views

__all__ = ["FRAMES", "SCENARIOS", "SHIELDS", "Task", "TeamRendering", "checked_actions",
           "scenario_of", "shield_of", "slot_count"]

FloatArray = NDArray[np.float64]
#: The frames an observation can be given in.
FRAMES = ("world", "relative")
#: Margin [m] of the observation box beyond the farthest a robot can get.
PAD = 1.0


def _norm(d: FloatArray) -> FloatArray:
    """Euclidean norm of each row of ``d`` (..., 2), elementwise.

    The same bits whatever the array's length (unlike ``np.linalg.norm``'s reduction).
    """
    return np.asarray(np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]))


def _slots(net: Network) -> list[list[tuple[bool, int]]]:
    """Each robot's constraint neighbours, in slot order.

    ``(True, e)``: it is the target of edge ``e`` (its view of the source), then
    ``(False, e)``: it is the source of ``e`` (its view of the target).
    """
    slots: list[list[tuple[bool, int]]] = [[] for _ in range(net.n)]
    for e in range(net.m):
        slots[int(net.target[e])].append((True, e))
    for e in range(net.m):
        slots[int(net.source[e])].append((False, e))
    return slots


def slot_count(network: Network) -> int:
    """``K``: the most constraint edges any robot of ``network`` has."""
    return max((len(s) for s in _slots(network)), default=0)


def _box(scenario: Scenario) -> tuple[FloatArray, FloatArray]:
    """Lower and upper corners [m] of the region no robot, view or set-point leaves."""
    net = scenario.network
    pts = np.concatenate([scenario.initial_positions(),
                          np.asarray(net.goal, dtype=float).reshape(-1, 2)])
    reach = (float(net.max_speed) * float(scenario.duration)
             + float(_norm(net.offset).max(initial=0.0)) + PAD)
    return pts.min(axis=0) - reach, pts.max(axis=0) + reach


def _bounds(scenario: Scenario, K: int, frame: str) -> tuple[FloatArray, FloatArray]:
    """The observation box of one run: low and high (n, 6 + 3K)."""
    lo, hi = _box(scenario)
    n = scenario.network.n
    low = np.zeros((n, 6 + 3 * K))
    high = np.zeros((n, 6 + 3 * K))
    pos = [0, 2, 4] + [6 + 3 * j for j in range(K)]
    for c in pos:
        if frame == "world":
            low[:, c:c + 2], high[:, c:c + 2] = lo, hi
        else:
            low[:, c:c + 2], high[:, c:c + 2] = -(hi - lo), hi - lo
    high[:, 8::3] = 1.0
    return low, high


class Task:
    """Observations, rewards, costs and ends of ``M`` runs joined into one network.

    Parameters
    ----------
    scenarios : sequence of Scenario
        The runs, with an equal number of robots ``n`` (one for a lone run).
    network : Network
        Their union (the scenario's own network for one run), runs' rows and edges
        contiguous and in order.
    frame : {"world", "relative"}
        The observation's frame (see the module's notes).
    goal_tolerance : float
        Distance [m] of a lead to its goal at which its run terminates.
    reward : callable, optional
        ``reward(scenario, before, after) -> float`` from the run's true positions
        (n, 2) [m] before and after the step; default: the module's reward.
    slots : int, optional
        ``K`` (default: the most of any robot of ``network``).

    Examples
    --------
    >>> import qpformation as qf
    >>> from qpformation.envs import Task
    >>> scenario = qf.scenarios.paper_line()
    >>> task = Task([scenario], scenario.network)
    >>> type(task).__name__
    'Task'
    """

    def __init__(self, scenarios: Sequence[Scenario], network: Network, *,
                 frame: str = "world", goal_tolerance: float = 0.05,
                 reward: Callable[[Scenario, FloatArray, FloatArray], Any] | None = None,
                 slots: int | None = None):
        if frame not in FRAMES:
            raise InvalidInputError(f"frame must be 'world' or 'relative', got {frame!r}")
        if reward is not None and not callable(reward):
            raise InvalidInputError(f"reward must be a callable reward(scenario, before, "
                                    f"after) -> float, got {reward!r}")
        self.goal_tolerance = v.real(goal_tolerance, "goal_tolerance", nonnegative=True)
        self.scenarios = list(scenarios)
        self.network = net = network
        self.frame = frame
        self.reward_fn = reward
        self.runs = M = len(self.scenarios)
        self.n = n = self.scenarios[0].network.n
        self.dt = float(self.scenarios[0].dt)
        self.K = K = slot_count(net) if slots is None else int(slots)
        self.size = 6 + 3 * K
        self.leads = net.leads
        goals = np.asarray(net.goal, dtype=float).reshape(-1, 2)
        self.goals = goals
        self.row0 = np.arange(M + 1, dtype=np.intp) * n
        self.edge0 = np.concatenate([[0], np.cumsum([sc.network.m
                                                     for sc in self.scenarios])]).astype(np.intp)
        self.team_goal = np.repeat(goals, n, axis=0)
        self.edge_run = np.repeat(np.arange(M), np.diff(self.edge0))
        self.slot_edge = np.full((net.n, K), -1, dtype=np.intp)
        self.slot_source = np.zeros((net.n, K), dtype=bool)
        for i, row in enumerate(_slots(net)):
            for j, (is_source, e) in enumerate(row[:K]):
                self.slot_edge[i, j] = e
                self.slot_source[i, j] = is_source
        lows, highs = zip(*(_bounds(sc, K, frame) for sc in self.scenarios))
        self.low = np.min(lows, axis=0)
        self.high = np.max(highs, axis=0)
        self._low = np.tile(self.low, (M, 1))
        self._high = np.tile(self.high, (M, 1))

    def observe(self, views: Views) -> FloatArray:
        """Every robot's observation (N, 6 + 3K), clipped to the box."""
        net = self.network
        own = views.own
        lead = views.leader
        sp = lead + net.offset
        sp[net.is_lead] = self.team_goal[net.is_lead]
        obs = np.zeros((net.n, self.size))
        if self.frame == "world":
            obs[:, 0:2], obs[:, 2:4], obs[:, 4:6] = own, sp, lead
        else:
            obs[:, 0:2], obs[:, 2:4], obs[:, 4:6] = own - self.team_goal, sp - own, lead - own
        for j in range(self.K):
            e = self.slot_edge[:, j]
            has = e >= 0
            ee = np.where(has, e, 0)
            src = self.slot_source[:, j]
            pos = views.source[ee]
            if views.target is not None:
                pos = np.where(src[:, None], pos, views.target[ee])
                present = has
            else:
                present = has & src
            if self.frame == "relative":
                pos = pos - own
            obs[:, 6 + 3 * j:8 + 3 * j] = np.where(present[:, None], pos, 0.0)
            obs[:, 8 + 3 * j] = present
        return np.clip(obs, self._low, self._high, out=obs)

    def lead_distance(self, positions: FloatArray) -> FloatArray:
        """Each run's lead's distance to its goal (M,) [m]."""
        return _norm(positions[self.leads] - self.goals)

    def rewards(self, before: FloatArray, after: FloatArray) -> FloatArray:
        """Each run's reward (M,) for a step from ``before`` to ``after`` (N, 2) [m]."""
        if self.reward_fn is not None:
            return self._custom(before, after)
        net = self.network
        err = _norm(after - after[net.leader] - net.offset)
        err[net.is_lead] = 0.0
        progress = self.lead_distance(before) - self.lead_distance(after)
        return np.asarray(progress - self.dt * err.reshape(self.runs, self.n).mean(axis=1))

    def _custom(self, before: FloatArray, after: FloatArray) -> FloatArray:
        out = np.empty(self.runs)
        assert self.reward_fn is not None
        for j, sc in enumerate(self.scenarios):
            a, b = self.row0[j], self.row0[j + 1]
            raw = v.user_call(self.reward_fn, "reward", (sc, before[a:b].copy(),
                                                         after[a:b].copy()), ())
            out[j] = float(raw)
        return out

    def costs(self, g: FloatArray) -> FloatArray:
        """Each run's cost (M,): its constraint edges with ``g > 0`` (m_total,)."""
        return np.bincount(self.edge_run[g > 0], minlength=self.runs).astype(float)

    def agent_costs(self, g: FloatArray) -> FloatArray:
        """Each robot's cost (N,): the violated constraint edges it is one of the robots of."""
        net = self.network
        bad = g > 0
        out = (np.bincount(net.source[bad], minlength=net.n)
               + np.bincount(net.target[bad], minlength=net.n))
        same = bad & (net.source == net.target)           # a robot's own (obstacle) edge
        out -= np.bincount(net.source[same], minlength=net.n)
        return out.astype(float)


#: The built-in scenarios an environment can be made of by name (``qf.scenarios``).
SCENARIOS = {"paper_line": library.paper_line, "paper_fig1": library.paper_fig1,
             "random_tree": library.random_tree,
             "random_faulted_tree": library.random_faulted_tree}


def scenario_of(scenario: Any, options: dict[str, Any] | None, where: str) -> Scenario:
    """A :class:`~qpformation.Scenario`, or the built-in one named ``scenario``.

    ``options`` are the keyword arguments of the named scenario's function
    (``qf.scenarios.NAME``); they are refused with a Scenario.

    Raises
    ------
    InvalidInputError
        An unknown name (the message lists the known ones), options with a Scenario
        or options the function does not take.
    InvalidTypeError
        Neither a Scenario nor a name.
    """
    if options is not None and not isinstance(options, dict):
        raise InvalidTypeError(f"{where}: scenario_options must be a dict of keyword "
                               f"arguments, got {type(options).__name__}")
    if isinstance(scenario, Scenario):
        if options:
            raise InvalidInputError(f"{where}: scenario_options apply to a scenario given "
                                    "by name, not to a Scenario")
        return scenario
    if not isinstance(scenario, str):
        raise InvalidTypeError(f"{where}: scenario must be a Scenario or the name of a "
                               f"built-in one ({', '.join(SCENARIOS)}), got "
                               f"{type(scenario).__name__}")
    if scenario not in SCENARIOS:
        raise InvalidInputError(f"{where}: unknown scenario id {scenario!r}; the built-in "
                                f"scenarios are {', '.join(SCENARIOS)} (or pass a Scenario)")
    try:
        return SCENARIOS[scenario](**(options or {}))  # type: ignore[operator]
    except QPFormationError:
        raise
    except TypeError as exc:                 # a missing or unknown keyword argument
        raise InvalidInputError(f"{where}: qf.scenarios.{scenario}: {exc}") from None


def checked_actions(action: Any, shape: tuple[int, ...], network: Network, t: float,
                    where: str) -> FloatArray:
    """An action as commands (N, 2) [m/s] for the rows of ``network``, checked.

    Raises
    ------
    InvalidTypeError
        Not numbers (a dtype other than integer or floating point).
    InvalidInputError
        Not of ``shape``.
    NonFiniteError
        A NaN or infinite command, naming the robot and the time ``t`` [s].
    """
    try:
        arr = np.asarray(action)
    except (TypeError, ValueError):
        raise InvalidTypeError(f"{where}: the action must be an array of numbers of shape "
                               f"{shape} [m/s], got {action!r:.80}") from None
    if arr.dtype.kind not in "iuf":
        raise InvalidTypeError(f"{where}: the action must be real numbers (integer or "
                               f"floating point) of shape {shape} [m/s], got dtype "
                               f"{arr.dtype}")
    if arr.shape != shape:
        raise InvalidInputError(f"{where}: the action must have shape {shape} (commands "
                                f"(vx, vy) [m/s] per robot), got {arr.shape}")
    u = arr.astype(np.float64).reshape(network.n, 2)
    guards.check_finite(u, network.robots, t, "command", "m/s", cause=f" (the action of {where})")
    return u


#: The shields an environment can filter its actions through (None: none).
SHIELDS = ("sampled", "paper", None)


def shield_of(shield: Any, gain: Any, where: str) -> QPSafetyFilter | None:
    """``QPSafetyFilter(gain, backend="exact", safety=shield)``, or None for no shield.

    A :class:`~qpformation.QPSafetyFilter` given as ``shield`` (to set its ``margin``,
    ``gamma``, ``give``, ...) is copied, so that environments never share one.
    """
    gain = v.real(gain, f"{where}: gain", positive=True)
    if isinstance(shield, QPSafetyFilter):
        return copy.deepcopy(shield)
    if shield not in SHIELDS:
        raise InvalidInputError(f"{where}: shield must be 'sampled', 'paper', None or a "
                                f"QPSafetyFilter, got {shield!r}")
    return None if shield is None else QPSafetyFilter(gain=gain, backend="exact",
                                                      safety=shield)


class TeamRendering:
    """The pictures of one environment's team: its frame, drawn on demand, and its window.

    Shared by the Gymnasium and the PettingZoo environment, so both draw alike:
    :meth:`draw` is the team at the stepper's current sample (robots coloured by their
    mode under ``gain``, constraint edges coloured by ``g``, headings where the model
    has them), :meth:`show` puts a frame in a window (``render_mode="human"``) shown
    ``fps`` times per second of simulated time, :meth:`close` releases both.
    """

    def __init__(self, scenario: Scenario, gain: float, fps: float):
        self.scenario, self.gain, self.fps = scenario, float(gain), float(fps)
        self._frame: TeamFrame | None = None
        self._window: TeamWindow | None = None

    def draw(self, stepper: Any) -> NDArray[np.uint8]:
        """The team at ``stepper``'s (a :class:`~qpformation.FormationEnv`) sample."""
        if self._frame is None:
            self._frame = TeamFrame(self.scenario)
        net = self.scenario.network
        q = stepper.positions
        modes = team_terms(net, stepper.views, self.gain).modes
        return self._frame.draw(q, modes, net.constraint_values(q), stepper.t,
                                stepper.headings)

    def show(self, frame: NDArray[np.uint8]) -> None:
        """Show ``frame`` in the window, opening it the first time."""
        if self._window is None:
            self._window = TeamWindow(fps=self.fps)
        self._window.show(frame)

    def close(self) -> None:
        """Release the figure and close the window (again: nothing)."""
        if self._frame is not None:
            self._frame.close()
            self._frame = None
        if self._window is not None:
            self._window.close()
            self._window = None
