"""``M`` episodes as one ``gymnasium.vector.VectorEnv``, stepped in one call, autoreset.

:class:`FormationVectorEnv` runs its sub-environments on
:class:`~qpformation.sim.vector.VectorStepper`: their teams joined into one network, one
shield call (the ``exact`` QP filter, vectorised over every robot) and one robot-model
step per period for all of them. Each sub-environment observes, is rewarded, costs and
ends exactly as a :class:`~.gym_.FormationGymEnv` of its scenario given the same
actions and seeds (``gymnasium.vector.SyncVectorEnv`` of those).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numpy.typing import NDArray

from ..analysis.frames import TeamFrame
from ..controllers.qp_filter import QPSafetyFilter
from ..errors import BatchError, InvalidInputError, InvalidTypeError, ResetNeededError
from ..laws import team_terms
from ..model.scenario import Scenario
from ..sim.vector import VectorStepper
from .gym_ import check_render_mode
from .task import Task, checked_actions, scenario_of, shield_of

__all__ = ["FormationVectorEnv"]

FloatArray = NDArray[np.float64]
_SEED_MAX = 2**31 - 1


class FormationVectorEnv(VectorEnv):  # type: ignore[misc]
    """``num_envs`` copies of a scenario (or ``scenarios``) as one vector environment.

    Every :meth:`step` takes the actions of every sub-environment, ``(M, n, 2)``
    commands [m/s], and steps them all through one shield call and one model step.
    Autoreset is Gymnasium's next-step mode (``metadata["autoreset_mode"]``): the
    step after a sub-environment terminates or is truncated resets it, ignoring its
    action, and returns its first observation with reward 0 and neither flag set.

    Parameters
    ----------
    num_envs : int
        ``M``, the number of sub-environments (copies of ``scenario``); with
        ``scenarios``, their number (or None).
    scenario : Scenario or str
        As :class:`~.gym_.FormationGymEnv` (with ``scenario_options``).
    shield : {"sampled", "paper", None} or QPSafetyFilter
        As :class:`~.gym_.FormationGymEnv` (a filter of one's own should use the
        ``exact`` backend, which keeps no state between steps).
    scenarios : sequence of Scenario, optional
        One scenario per sub-environment instead of copies; they must share the
        control period, the robot model, the number of robots and of constraint edges.
    reward, frame, goal_tolerance, gain, scenario_options
        As :class:`~.gym_.FormationGymEnv`.
    render_mode : {"rgb_array"}, optional
        :meth:`render` returns one frame per sub-environment (slow for large ``M``).

    Attributes
    ----------
    single_action_space, single_observation_space : Box
        A sub-environment's, as :class:`~.gym_.FormationGymEnv`'s.
    action_space, observation_space : Box (M, n, 2), (M, n, 6 + 3K)
    stepper : VectorStepper
        The batch simulator underneath.

    Notes
    -----
    **Seeding.** ``reset(seed=s)`` seeds sub-environment ``j`` with ``s + j`` (a list
    gives each its own), as ``SyncVectorEnv`` does; each draws its sensing seeds from
    its own generator, at that reset and at each autoreset.

    **Info** (a dict of arrays over sub-environments, each key with its ``"_key"``
    mask): ``"t"`` [s], ``"cost"``, ``"constraint_values"`` (M, m) and the reset's
    ``"sensing_seed"`` (masked to the sub-environments reset at this call), the
    step's ``"lead_to_goal"`` [m], ``"command"`` (M, n, 2) [m/s] and ``"modes"``
    (M, n) (masked to those that stepped).

    Examples
    --------
    >>> from qpformation.envs import FormationVectorEnv
    >>> env = FormationVectorEnv(num_envs=4, scenario="paper_line", shield="sampled")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape                                         # (M, n, 6 + 3K)
    (4, 3, 12)
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int | None = 1, scenario: Scenario | str = "paper_line",
                 shield: str | QPSafetyFilter | None = "sampled", *,
                 scenarios: Sequence[Scenario] | None = None,
                 reward: Callable[[Scenario, FloatArray, FloatArray], Any] | None = None,
                 frame: str = "world", goal_tolerance: float = 0.05, gain: float = 1.0,
                 render_mode: str | None = None,
                 scenario_options: dict[str, Any] | None = None):
        where = "FormationVectorEnv"
        self.render_mode = check_render_mode(render_mode, ("rgb_array",), where)
        scs = self._scenarios(num_envs, scenario, scenarios, scenario_options, where)
        self.num_envs = M = len(scs)
        self.shield = shield
        controller = shield_of(shield, gain, where)
        self.stepper = VectorStepper(scs, controller)
        net = self.network = self.stepper.network
        self.scenarios = scs
        self.task = Task(scs, net, frame=frame, goal_tolerance=goal_tolerance, reward=reward)
        self.gain = float(gain)
        self.n, self.m = scs[0].network.n, scs[0].network.m
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / scs[0].dt}
        # each robot's own speed limit (a mixed team's robots differ)
        v_max = np.repeat(np.asarray(scs[0].network.max_speeds, dtype=float)[:, None], 2,
                          axis=1)
        self.single_action_space = spaces.Box(-v_max, v_max, dtype=np.float64)
        self.single_observation_space = spaces.Box(self.task.low, self.task.high,
                                                   dtype=np.float64)
        self.action_space = batch_space(self.single_action_space, M)
        self.observation_space = batch_space(self.single_observation_space, M)
        self._rngs: list[np.random.Generator | None] = [None] * M
        self._autoreset = np.zeros(M, dtype=bool)
        self._views: Any = None
        self._frames: dict[int, TeamFrame] = {}

    @staticmethod
    def _scenarios(num_envs: Any, scenario: Any, scenarios: Any, options: Any,
                   where: str) -> list[Scenario]:
        if scenarios is not None:
            if isinstance(scenarios, (str, Scenario)) or not hasattr(scenarios, "__iter__"):
                raise InvalidTypeError(f"{where}: scenarios must be a sequence of Scenario, "
                                       f"got {type(scenarios).__name__}")
            scs = list(scenarios)
            if not scs:
                raise InvalidInputError(f"{where}: scenarios is empty")
            for j, sc in enumerate(scs):
                if not isinstance(sc, Scenario):
                    raise InvalidTypeError(f"{where}: scenarios[{j}] is a "
                                           f"{type(sc).__name__}, not a Scenario")
            if num_envs is not None and num_envs != len(scs):
                raise InvalidInputError(f"{where}: num_envs = {num_envs!r} but "
                                        f"{len(scs)} scenarios are given")
            first = scs[0].network
            for j, sc in enumerate(scs[1:], 1):
                if (sc.network.n, sc.network.m) != (first.n, first.m):
                    raise BatchError(f"{where}: scenarios[{j}] has {sc.network.n} robots and "
                                     f"{sc.network.m} constraint edges, scenarios[0] "
                                     f"{first.n} and {first.m}; sub-environments share "
                                     "their spaces")
            return scs
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) \
                or num_envs < 1:
            raise InvalidInputError(f"{where}: num_envs must be an integer >= 1, got "
                                    f"{num_envs!r}")
        sc = scenario_of(scenario, options, where)
        return [sc] * int(num_envs)

    # -- episodes ---------------------------------------------------------------------
    def reset(self, *, seed: int | Sequence[int] | None = None,
              options: dict[str, Any] | None = None) -> tuple[FloatArray, dict[str, Any]]:
        """Start every sub-environment at ``t = 0``.

        Parameters
        ----------
        seed : int or sequence of int, optional
            ``s`` seeds sub-environment ``j`` with ``s + j``; a sequence, one each.
        options : dict, optional
            None or empty (no reset options are taken).

        Returns
        -------
        observations : ndarray (M, n, 6 + 3K)
        infos : dict
        """
        M = self.num_envs
        if options:
            raise InvalidInputError(f"FormationVectorEnv.reset takes no options, got "
                                    f"{sorted(options)}")
        if seed is None:
            seeds: list[Any] = [None] * M
        elif isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            super().reset(seed=int(seed))
            seeds = [int(seed) + j for j in range(M)]
        else:
            seeds = list(seed)  # type: ignore[arg-type]
            if len(seeds) != M:
                raise InvalidInputError(f"FormationVectorEnv.reset: {len(seeds)} seeds for "
                                        f"{M} sub-environments")
        for j, s in enumerate(seeds):
            if s is not None or self._rngs[j] is None:
                self._rngs[j] = seeding.np_random(s)[0]
        sensing = self._draw_seeds(np.ones(M, dtype=bool))
        self.stepper.reset(None, sensing)
        self._views = self.stepper.observe()
        self._autoreset[:] = False
        g = self.network.constraint_values(self.stepper.positions)
        every = np.ones(M, dtype=bool)
        infos: dict[str, Any] = {}
        _put(infos, "t", np.zeros(M), every)
        _put(infos, "sensing_seed", np.array(sensing), every)
        _put(infos, "constraint_values", g.reshape(M, self.m), every)
        _put(infos, "cost", self.task.costs(g), every)
        return self._observe(), infos

    def _draw_seeds(self, which: NDArray[np.bool_]) -> list[int]:
        out = []
        for j in np.flatnonzero(which):
            rng = self._rngs[j]
            assert rng is not None
            out.append(int(rng.integers(_SEED_MAX)))
        return out

    def _observe(self) -> FloatArray:
        return self.task.observe(self._views).reshape(self.num_envs, self.n, -1)

    def step(self, actions: Any) -> tuple[FloatArray, FloatArray, NDArray[np.bool_],
                                          NDArray[np.bool_], dict[str, Any]]:
        """One control period of every sub-environment; ``actions`` (M, n, 2) [m/s].

        Raises
        ------
        ResetNeededError
            Before the first :meth:`reset`.
        InvalidTypeError, InvalidInputError, NonFiniteError
            Actions that are not real numbers, of the wrong shape, or not finite
            (naming the sub-environment and robot, ``"j/R2"``).
        """
        if self._views is None:
            raise ResetNeededError("FormationVectorEnv.step: call reset() first")
        st, task, M = self.stepper, self.task, self.num_envs
        u = checked_actions(actions, (M, self.n, 2), self.network,
                            float(st.k[0]) * st.dt, "FormationVectorEnv.step")
        pending = self._autoreset.copy()
        before = st.positions
        out = st.act(self._views, u)
        if pending.any():
            st.reset(pending, self._draw_seeds(pending))
        self._views = st.observe()
        after = st.positions
        g = self.network.constraint_values(after)
        rewards = task.rewards(before, after)
        rewards[pending] = 0.0
        dist = task.lead_distance(after)
        terminated = (dist <= task.goal_tolerance) & ~pending
        truncated = (st.k >= st.steps) & ~terminated & ~pending
        self._autoreset = terminated | truncated
        stepped = ~pending
        infos: dict[str, Any] = {}
        _put(infos, "t", st.k * st.dt, np.ones(M, dtype=bool))
        _put(infos, "cost", task.costs(g), np.ones(M, dtype=bool))
        _put(infos, "constraint_values", g.reshape(M, self.m), np.ones(M, dtype=bool))
        _put(infos, "lead_to_goal", dist, stepped)
        _put(infos, "command", out.u.reshape(M, self.n, 2).copy(), stepped)
        _put(infos, "modes", np.asarray(out.modes, dtype=np.int8).reshape(M, self.n), stepped)
        if pending.any():
            seeds = np.zeros(M, dtype=np.int64)
            seeds[pending] = [st.seeds[j] for j in np.flatnonzero(pending)]
            _put(infos, "sensing_seed", seeds, pending)
        return self._observe(), rewards, terminated, truncated, infos

    # -- pictures ---------------------------------------------------------------------
    def render(self) -> tuple[NDArray[np.uint8], ...] | None:
        """One ``(480, 480, 3)`` uint8 frame per sub-environment (``"rgb_array"``), or None."""
        if self.render_mode is None:
            return None
        if self._views is None:
            raise ResetNeededError("FormationVectorEnv.render: call reset() first")
        st = self.stepper
        q = st.positions
        modes = team_terms(self.network, self._views, self.gain).modes
        g = self.network.constraint_values(q)
        names = self.scenarios[0].robot.state_names
        frames = []
        for j, sc in enumerate(self.scenarios):
            a, b = st.row0[j], st.row0[j + 1]
            e0, e1 = st.edge0[j], st.edge0[j + 1]
            frame = self._frames.get(id(sc))
            if frame is None:
                frame = self._frames[id(sc)] = TeamFrame(sc)
            heads = st.state[a:b, names.index("theta")] if "theta" in names else None
            frames.append(frame.draw(q[a:b], modes[a:b], g[e0:e1], float(st.k[j]) * st.dt,
                                     heads))
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        """Release the frames' figures."""
        for frame in self._frames.values():
            frame.close()
        self._frames.clear()


def _put(infos: dict[str, Any], key: str, values: Any, mask: NDArray[np.bool_]) -> None:
    """``infos[key] = values`` with Gymnasium's mask ``infos["_" + key]``."""
    infos[key] = values
    infos["_" + key] = mask.copy()
