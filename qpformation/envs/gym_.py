"""A scenario as a Gymnasium environment: the team's commands in, one observation out.

:class:`FormationGymEnv` wraps the low-level stepper :class:`~qpformation.FormationEnv`
with Gymnasium's API: spaces, ``reset(seed=, options=) -> (obs, info)``, ``step(action)
-> (obs, reward, terminated, truncated, info)`` with a per-step ``cost`` in ``info``
(the safety-gymnasium convention), ``render()`` and ``close()``. Its observations,
rewards and costs are those of :mod:`.task`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from ..controllers.qp_filter import QPSafetyFilter
from ..errors import InvalidInputError, ResetNeededError, RunEndedError
from ..model.scenario import Scenario
from ..sim.result import SimResult
from ..sim.stepped import FormationEnv
from .task import Task, TeamRendering, checked_actions, scenario_of, shield_of

__all__ = ["RENDER_MODES", "FormationGymEnv"]

FloatArray = NDArray[np.float64]
#: The render modes the environments offer.
RENDER_MODES = ("rgb_array", "human")


def check_render_mode(render_mode: Any, modes: tuple[str, ...], where: str) -> str | None:
    """``render_mode`` if it is None or one of ``modes``; else an error naming it."""
    if render_mode is not None and render_mode not in modes:
        raise InvalidInputError(f"{where}: render_mode {render_mode!r} is not offered; the "
                                f"render modes are {', '.join(map(repr, modes))} or None")
    return render_mode  # type: ignore[no-any-return]


class FormationGymEnv(gym.Env):  # type: ignore[misc]
    """One scenario's team as a Gymnasium environment, optionally shielded.

    Each :meth:`step` is one control period ``dt`` [s] of the scenario: the action is
    every robot's velocity command, filtered by the shield if there is one
    (``QPSafetyFilter(safety=shield)``, with ``"sampled"``: ``g ≤ 0`` kept at every
    sample for single integrators whatever the action), held for the period with the
    robot model's limits and the faults in force.

    Parameters
    ----------
    scenario : Scenario or str
        The team, its faults and its sensing; or the name of a built-in scenario
        (``"paper_line"``, ``"paper_fig1"``, ``"random_tree"``,
        ``"random_faulted_tree"``: ``qf.scenarios.NAME(**scenario_options)``).
    shield : {"sampled", "paper", None} or QPSafetyFilter
        The QP safety filter's condition (``QPSafetyFilter(gain, backend="exact",
        safety=shield)``), or None: the action applied as it is; or a filter of one's
        own (its ``margin`` for noisy views, ``gamma``, ``give``), copied.
    reward : callable, optional
        ``reward(scenario, before, after) -> float`` from the true positions (n, 2)
        [m] before and after the step; default: the lead's progress to its goal minus
        ``dt`` times the team's mean formation error [m] (:mod:`qpformation.envs.task`).
    frame : {"world", "relative"}
        The observation's frame (:mod:`qpformation.envs.task`).
    goal_tolerance : float
        Distance [m] of the lead to its goal at which the episode terminates.
    gain : float
        ``k`` [1/s] of a named shield's SAFE law (where its modes need it), and of the
        modes drawn by :meth:`render`.
    render_mode : {"rgb_array", "human"}, optional
        ``"rgb_array"``: :meth:`render` returns the team as an ``(480, 480, 3)``
        uint8 picture; ``"human"``: every reset and step shows it in a matplotlib
        window (an interactive backend is needed to see it).
    scenario_options : dict, optional
        Keyword arguments of a scenario given by name.

    Attributes
    ----------
    action_space : Box (n, 2), float64
        Each robot's command ``(vx, vy)`` [m/s] in ``[−max_speed, max_speed]``,
        rows in ``scenario.robots`` order (the robot model saturates the norm).
    observation_space : Box (n, 6 + 3K), float64
        One row per robot (:mod:`qpformation.envs.task`): its position, set-point and
        view of its leader, then its view of each constraint neighbour, all bounded.
    stepper : FormationEnv
        The low-level stepper underneath (its :meth:`~FormationEnv.result` is the
        episode so far; :meth:`result` gives it too).

    Notes
    -----
    **Seeding.** ``reset(seed=s)`` seeds :attr:`np_random` (Gymnasium's generator),
    and the episode's sensing seed is drawn from it, so ``reset(seed=s)`` repeats an
    episode exactly and a ``reset()`` after it draws the next sensing seed (with
    perfect sensing every episode is the same). ``info["sensing_seed"]`` says which.

    **Info.** ``reset``: ``"t"`` (0 s), ``"sensing_seed"``, ``"constraint_values"``
    (m,) and ``"cost"`` at the start. ``step``: ``"t"``, the time reached [s];
    ``"cost"``: the number of constraint edges with true ``g > 0`` there;
    ``"constraint_values"`` (m,): true ``g`` there; ``"lead_to_goal"`` [m];
    ``"command"`` (n, 2): the commands held, after the shield [m/s];
    ``"modes"`` (n,): each robot's mode at the sample stepped from.

    **Ends.** ``terminated`` when the lead is within ``goal_tolerance`` of its goal;
    ``truncated`` at the scenario's duration (``scenario.steps`` steps). A step
    after either, without :meth:`reset`, raises
    :class:`~qpformation.errors.RunEndedError`.

    Examples
    --------
    >>> from qpformation.envs import FormationGymEnv
    >>> env = FormationGymEnv("paper_line", shield="sampled")
    >>> obs, info = env.reset(seed=0)
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    >>> int(info["cost"])                                # violated edges: none, shielded
    0
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": 20}

    def __init__(self, scenario: Scenario | str = "paper_line",
                 shield: str | QPSafetyFilter | None = "sampled", *,
                 reward: Callable[[Scenario, FloatArray, FloatArray], Any] | None = None,
                 frame: str = "world", goal_tolerance: float = 0.05, gain: float = 1.0,
                 render_mode: str | None = None,
                 scenario_options: dict[str, Any] | None = None):
        where = "FormationGymEnv"
        self.render_mode = check_render_mode(render_mode, RENDER_MODES, where)
        self.scenario = sc = scenario_of(scenario, scenario_options, where)
        self.shield = shield
        controller = shield_of(shield, gain, where)
        if controller is not None:
            controller.reset(sc.network, sc.dt)   # refuse a scenario it cannot guard now
        self.stepper = FormationEnv(sc, controller)
        net = self.network = sc.network
        self.task = Task([sc], net, frame=frame, goal_tolerance=goal_tolerance,
                         reward=reward)
        self.gain = float(gain)
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / sc.dt}
        # each robot's own speed limit (a mixed team's robots differ)
        v_max = np.repeat(np.asarray(net.max_speeds, dtype=float)[:, None], 2, axis=1)
        self.action_space = spaces.Box(-v_max, v_max, dtype=np.float64)
        self.observation_space = spaces.Box(self.task.low, self.task.high,
                                            dtype=np.float64)
        self._started = False
        self._ended = False
        self._pictures = TeamRendering(sc, gain, float(self.metadata["render_fps"]))

    # -- the episode ------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[FloatArray, dict[str, Any]]:
        """Start an episode at ``t = 0``; ``seed`` reseeds :attr:`np_random`.

        Parameters
        ----------
        seed : int, optional
        options : dict, optional
            None or empty (the environment takes no reset options).

        Returns
        -------
        observation : ndarray (n, 6 + 3K)
        info : dict
            ``"t"``, ``"sensing_seed"``, ``"constraint_values"``, ``"cost"``.
        """
        if options:
            raise InvalidInputError(f"FormationGymEnv.reset takes no options, got "
                                    f"{sorted(options)}")
        super().reset(seed=seed)
        sensing_seed = int(self.np_random.integers(2**31 - 1))
        views = self.stepper.reset(seed=sensing_seed)
        self._started, self._ended = True, False
        g = self.network.constraint_values(self.stepper.positions)
        info = {"t": 0.0, "sensing_seed": sensing_seed, "constraint_values": g,
                "cost": float(self.task.costs(g)[0])}
        if self.render_mode == "human":
            self.render()
        return self.task.observe(views), info

    def step(self, action: Any) -> tuple[FloatArray, float, bool, bool, dict[str, Any]]:
        """One control period with ``action``: every robot's command (n, 2) [m/s].

        Raises
        ------
        ResetNeededError
            Before the first :meth:`reset`.
        RunEndedError
            After the episode terminated or was truncated (call :meth:`reset`).
        InvalidTypeError
            An action that is not real numbers.
        InvalidInputError
            An action of the wrong shape.
        NonFiniteError
            A NaN or infinite command, naming the robot and the time.
        """
        if not self._started:
            raise ResetNeededError("FormationGymEnv.step: call reset() first")
        if self._ended:
            raise RunEndedError("FormationGymEnv.step: the episode has ended (terminated "
                                "or truncated); call reset()")
        st = self.stepper
        u = checked_actions(action, (self.network.n, 2), self.network, st.t,
                            "FormationGymEnv.step")
        before = st.positions
        views, out = st.step(u)
        after = out["positions"]
        task = self.task
        g = out["constraint_values"]
        dist = float(task.lead_distance(after)[0])
        terminated = dist <= task.goal_tolerance
        truncated = bool(out["done"]) and not terminated
        self._ended = terminated or truncated
        info = {"t": st.t, "cost": float(task.costs(g)[0]), "constraint_values": g,
                "lead_to_goal": dist, "command": out["output"].u.copy(),
                "modes": np.array(out["output"].modes, dtype=np.int8)}
        reward = float(task.rewards(before, after)[0])
        if self.render_mode == "human":
            self.render()
        return task.observe(views), reward, terminated, truncated, info

    def result(self) -> SimResult:
        """The episode so far as a :class:`~qpformation.SimResult` (plots, metrics)."""
        return self.stepper.result()

    # -- pictures ---------------------------------------------------------------------
    def render(self) -> NDArray[np.uint8] | None:
        """The team now: a uint8 ``(480, 480, 3)`` array (``"rgb_array"``); else None.

        ``"human"`` shows it in a window instead; no render mode: nothing.
        """
        if self.render_mode is None:
            return None
        if not self._started:
            raise ResetNeededError("FormationGymEnv.render: call reset() first")
        frame = self._pictures.draw(self.stepper)
        if self.render_mode == "rgb_array":
            return frame
        self._pictures.show(frame)
        return None

    def close(self) -> None:
        """Release the figure and close the window (again: nothing)."""
        self._pictures.close()
