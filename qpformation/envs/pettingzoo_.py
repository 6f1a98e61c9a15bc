"""A scenario as a PettingZoo ``ParallelEnv``, on :class:`~qpformation.FormationEnv`.

One agent per robot: its row of the team's observation (:mod:`.task`), its own
velocity command, its share of the reward and of the cost.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from .. import _validate as v
from ..controllers.qp_filter import QPSafetyFilter
from ..errors import InvalidInputError, InvalidTypeError, RunEndedError
from ..model.scenario import Scenario
from ..model.views import Views
from ..sim.stepped import FormationEnv
from .gym_ import RENDER_MODES, check_render_mode
from .task import Task, TeamRendering, shield_of

__all__ = ["FormationParallelEnv", "default_reward", "parallel_env"]

FloatArray = NDArray[np.float64]
Reward = Callable[[Scenario, FloatArray, FloatArray], Any]


def default_reward(scenario: Scenario, before: FloatArray, after: FloatArray) -> FloatArray:
    """Progress of the lead to its goal minus each robot's formation error, per step.

    .. math::
        r_i = \\|q_\\ell(t_k) - q_g\\| - \\|q_\\ell(t_{k+1}) - q_g\\|
              - dt\\,\\|q_i(t_{k+1}) - q_{l(i)}(t_{k+1}) - o_i\\|

    with ``ℓ`` the lead, ``q_g`` its goal, ``l(i)`` robot ``i``'s leader and ``o_i`` its
    offset (the lead's own error term is 0). Over a run the sum is the lead's progress
    [m] minus the time integral of the robot's formation error [m·s].

    Parameters
    ----------
    scenario : Scenario
    before, after : ndarray (n, 2)
        True positions [m] at the start and the end of the step.

    Returns
    -------
    ndarray (n,)
        One reward per robot [m].

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.envs import default_reward
    >>> scenario = qf.scenarios.paper_line()
    >>> before = np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.0]])
    >>> default_reward(scenario, before, before + [0.0, 0.01]).round(3).tolist()   # one per robot
    [0.01, 0.01, 0.01]
    """
    net = scenario.network
    goal = np.asarray(net.goal, dtype=float).reshape(-1, 2)[0]
    progress = (np.linalg.norm(before[net.lead] - goal)
                - np.linalg.norm(after[net.lead] - goal))
    err = np.linalg.norm(after - after[net.leader] - net.offset, axis=1)
    err[net.is_lead] = 0.0
    return np.asarray(progress - scenario.dt * err, dtype=float)


def _by_agent(raw: Any, names: Sequence[str]) -> Any:
    """A reward given as a dict by agent, as a list in ``names`` order (0 where absent)."""
    return [raw.get(a, 0.0) for a in names] if isinstance(raw, dict) else raw


class FormationParallelEnv(ParallelEnv):  # type: ignore[misc]
    """One agent per robot of a scenario; see :func:`parallel_env`.

    Examples
    --------
    >>> import qpformation as qf
    >>> from qpformation.envs import FormationParallelEnv, parallel_env
    >>> isinstance(parallel_env(qf.scenarios.paper_line()), FormationParallelEnv)
    True
    """

    metadata = {"name": "qpformation_formation_v0", "render_modes": list(RENDER_MODES),
                "render_fps": 20, "is_parallelizable": True}

    def __init__(self, scenario: Scenario, shield: str | QPSafetyFilter | None = "sampled",
                 reward: Reward | None = None, seed: int = 0, gain: float = 1.0,
                 goal_tolerance: float = 0.05, render_mode: str | None = None,
                 frame: str = "world"):
        where = "parallel_env"
        self.render_mode = check_render_mode(render_mode, RENDER_MODES, where)
        if not isinstance(scenario, Scenario):
            raise InvalidTypeError(f"parallel_env takes a Scenario, got "
                                   f"{type(scenario).__name__}")
        controller = shield_of(shield, gain, where)
        if reward is not None and not callable(reward):
            raise InvalidInputError(f"parallel_env: reward must be a callable "
                                    f"reward(scenario, before, after) -> (n,), got {reward!r}")
        self.goal_tolerance = v.real(goal_tolerance, "parallel_env.goal_tolerance",
                                     nonnegative=True)
        self.scenario = scenario
        self.shield = shield
        self.gain = float(gain)
        self.reward_fn: Reward = reward if reward is not None else default_reward
        if controller is not None:
            controller.reset(scenario.network, scenario.dt)
        self.env = FormationEnv(scenario, controller, seed=seed)
        net = self.network = scenario.network
        self.task = Task([scenario], net, frame=frame, goal_tolerance=goal_tolerance)
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / scenario.dt}
        self.possible_agents = list(net.robots)
        self.agents: list[str] = []
        self.slots = self.task.K
        self._obs_space = spaces.Box(self.task.low[0], self.task.high[0], dtype=np.float64)
        # one Box per robot: a mixed team's robots have their own speed limits
        self._act_spaces = {r: spaces.Box(-float(v), float(v), shape=(2,), dtype=np.float64)
                            for r, v in zip(net.robots, net.max_speeds)}
        self._goal = np.asarray(net.goal, dtype=float).reshape(-1, 2)[0]
        self._pictures = TeamRendering(scenario, gain, 1.0 / scenario.dt)

    # -- spaces -----------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        """The observation space of ``agent`` (one bounded object, the same for every robot)."""
        self._known(agent)
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Box:
        """The velocity command ``(vx, vy)`` [m/s] in ``[−max_speed, max_speed]²`` of ``agent``."""
        self._known(agent)
        return self._act_spaces[agent]

    def _known(self, agent: str) -> None:
        if agent not in self.network:
            raise InvalidInputError(f"parallel_env: unknown agent {agent!r}; agents are "
                                    f"{self.possible_agents}")

    # -- observations -----------------------------------------------------------------
    def _observe(self, views: Views) -> dict[str, FloatArray]:
        obs = self.task.observe(views)
        return {name: obs[i].copy() for i, name in enumerate(self.network.robots)}

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, FloatArray], dict[str, dict[str, Any]]]:
        """Start again at ``t = 0``; ``seed``: a new sensing seed (default: the same)."""
        views = self.env.reset(seed=seed)
        self.agents = list(self.possible_agents)
        if self.render_mode == "human":
            self.render()
        return self._observe(views), {a: {"t": 0.0} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict[str, FloatArray], dict[str, float],
                                                     dict[str, bool], dict[str, bool],
                                                     dict[str, dict[str, Any]]]:
        """Every live robot's velocity command [m/s] for one control period.

        A robot without an action (none given, or a run already over for it)
        commands zero.

        Raises
        ------
        RunEndedError
            Every agent has terminated or been truncated (call :meth:`reset`).
        QPFormationError
            An action for an unknown agent, of the wrong shape, or not finite.
        """
        if not self.agents:
            raise RunEndedError("parallel_env.step: the run is over (every agent terminated "
                                "or truncated); call reset()")
        if not isinstance(actions, dict):
            raise InvalidTypeError(f"parallel_env.step takes a dict of actions by agent, got "
                                   f"{type(actions).__name__}")
        for a in actions:
            self._known(a)
        commands = {r: actions.get(r, (0.0, 0.0)) for r in self.possible_agents}
        before = self.env.positions
        views, info = self.env.step(commands)
        after = info["positions"]
        names = self.possible_agents
        arr = v.user_call(lambda *a: _by_agent(self.reward_fn(*a), names),
                          "parallel_env: reward", (self.scenario, before, after),
                          (len(names),), rows=names)
        rewards = {a: float(r) for a, r in zip(names, arr)}
        done_goal = bool(np.linalg.norm(after[self.network.lead] - self._goal)
                         <= self.goal_tolerance)
        out = info["output"]
        obs = self._observe(views)
        agents = self.agents
        term = {a: done_goal for a in agents}
        trunc = {a: info["done"] and not done_goal for a in agents}
        cost = self.task.agent_costs(info["constraint_values"])
        infos = {a: {"t": info["t"] + self.scenario.dt,
                     "mode": int(out.modes[self.network.index(a)]),
                     "command": out.u[self.network.index(a)].copy(),
                     "cost": float(cost[self.network.index(a)])} for a in agents}
        obs = {a: obs[a] for a in agents}
        rew = {a: rewards[a] for a in agents}
        if done_goal or info["done"]:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs, rew, term, trunc, infos

    def state(self) -> FloatArray:
        """The true positions of every robot, flattened (2n,) [m]."""
        return self.env.positions.reshape(-1)

    def result(self) -> Any:
        """The run so far as a :class:`~qpformation.SimResult`."""
        return self.env.result()

    def render(self) -> NDArray[np.uint8] | None:
        """The team now: a uint8 ``(480, 480, 3)`` array (``"rgb_array"``); else None.

        The frame shows every robot coloured by mode, the constraint edges (red where
        violated), the sensing radii and the goal; ``"human"`` shows it in a window.
        """
        if self.render_mode is None:
            return None
        frame = self._pictures.draw(self.env)
        if self.render_mode == "rgb_array":
            return frame
        self._pictures.show(frame)
        return None

    def close(self) -> None:
        """Release the figure and close the window (again: nothing)."""
        self._pictures.close()


def parallel_env(scenario: Scenario, shield: str | QPSafetyFilter | None = "sampled",
                 reward: Reward | None = None, *, seed: int = 0, gain: float = 1.0,
                 goal_tolerance: float = 0.05, render_mode: str | None = None,
                 frame: str = "world") -> FormationParallelEnv:
    """A PettingZoo ``ParallelEnv`` of ``scenario``: one agent per robot.

    Parameters
    ----------
    scenario : Scenario
        The team, its faults and its sensing.
    shield : {"sampled", "paper", None} or QPSafetyFilter
        Filter the agents' commands through ``QPSafetyFilter(safety=shield)``
        (``"sampled"``: ``g ≤ 0`` kept, on every model, whatever the actions);
        None: apply them as they are; or a filter of one's own, copied.
    reward : callable, optional
        ``reward(scenario, before, after)`` with the true positions (n, 2) [m] before
        and after the step, returning one reward per robot, (n,) or a dict by robot
        name; default :func:`default_reward`.
    seed : int
        Sensing seed (``reset(seed=...)`` changes it).
    gain : float
        ``k`` [1/s] of the shield's SAFE law (used where its modes need it).
    goal_tolerance : float
        Distance [m] of the lead to its goal at which every agent terminates.
    render_mode : {"rgb_array", "human"}, optional
        ``"rgb_array"``: :meth:`~FormationParallelEnv.render` returns the team as a
        ``(480, 480, 3)`` uint8 picture; ``"human"``: every reset and step shows it.
    frame : {"world", "relative"}
        The observation's frame (:mod:`qpformation.envs.task`).

    Returns
    -------
    FormationParallelEnv
        Agents: the robot names. Observation of each (a bounded Box, float64,
        ``6 + 3K``; its row of :mod:`qpformation.envs.task`'s observation): its own
        position, its set-point (its view of its leader plus its offset; the lead:
        its goal), its view of its leader (the lead: itself), then ``K`` slots
        (``K``: the most constraint edges any robot has) of ``(x, y, present)``: its
        view of the source of each constraint it is the target of, then of the
        target of each it is the source of, padded with zeros (``present`` 0). Action:
        its velocity command [m/s], a Box of ``±max_speed`` per axis, the robot's own
        speed limit in a mixed team (the robot model saturates its norm). Terminations:
        when the lead is within
        ``goal_tolerance`` of its goal; truncations: at the scenario's duration.
        ``infos[agent]``: ``"t"`` [s], ``"mode"``, ``"command"`` (the shielded command
        held, [m/s]) and ``"cost"``: the constraint edges it is one of the robots of
        that are violated (true ``g > 0``) at the sample reached.
        :meth:`FormationParallelEnv.result` gives the run's
        :class:`~qpformation.SimResult`.

    Examples
    --------
    >>> import qpformation as qf
    >>> from qpformation.envs import parallel_env
    >>> env = parallel_env(qf.scenarios.paper_line(duration=1.0), shield="sampled")
    >>> observations, infos = env.reset(seed=0)
    >>> env.agents, observations["R2"].shape
    (['R1', 'R2', 'R3'], (12,))
    """
    return FormationParallelEnv(scenario, shield, reward, seed, gain, goal_tolerance,
                                render_mode, frame)
