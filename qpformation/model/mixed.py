"""A team of robots of several models: one robot model per robot row."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import InvalidInputError, InvalidTypeError
from .robots import Kinematics, ModelStep, RobotModel, checked_commands, kinematics_of

__all__ = ["MixedTeam", "per_robot"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def _union(names: Sequence[tuple[str, ...]]) -> tuple[str, ...]:
    """The names of several models' columns, each once, in order of first appearance."""
    out: list[str] = []
    for group in names:
        out.extend(n for n in group if n not in out)
    return tuple(out)


@v.checked_arguments
@dataclass(frozen=True, eq=False)
class MixedTeam:
    """Robots of different models (and speed limits) in one team, one model per robot.

    ``Scenario(robot={"R1": qf.CarLike(), "R2": qf.SingleIntegrator(0.3), ...})`` makes
    one; it follows the :class:`~qpformation.RobotModel` protocol, so the simulator,
    the batch simulator and the environments step it as they step one model: each
    group of robots with equal models is stepped by its model on its own rows.

    Parameters
    ----------
    robots : tuple of str
        Robot names in row order.
    models : tuple of RobotModel
        The model of each robot, in the same order.

    Notes
    -----
    The state columns are the union of the models' (``x, y`` and, with any robot that
    turns, ``theta``); a robot whose model has no heading keeps its initial one. The
    input columns are the union of the models' inputs, NaN where a robot's model has
    no such input. ``max_speed`` is the largest speed limit; the per-robot limits are
    in :attr:`~qpformation.model.Network.max_speeds`.

    Examples
    --------
    >>> import qpformation as qf
    >>> team = {"R1": qf.SingleIntegrator(0.2), "R2": qf.Unicycle(), "R3": qf.CarLike()}
    >>> line = qf.scenarios.paper_line()
    >>> scenario = qf.Scenario(formation=line.formation, constraints=line.constraints,
    ...                        initial=line.initial, robot=team, duration=1.0)
    >>> type(scenario.robot).__name__, scenario.robot.robots
    ('MixedTeam', ('R1', 'R2', 'R3'))
    """

    robots: tuple[str, ...]
    models: tuple[Any, ...]
    groups: tuple[tuple[Any, IntArray], ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        robots, models = tuple(self.robots), tuple(self.models)
        if len(robots) != len(models):
            raise InvalidInputError(f"MixedTeam: {len(robots)} robots but {len(models)} models")
        for r, m in zip(robots, models):
            if isinstance(m, MixedTeam):
                raise InvalidTypeError(f"MixedTeam: robot {r!r}'s model is a MixedTeam; give "
                                       "each robot its own model")
            if not isinstance(m, RobotModel):
                raise InvalidTypeError(f"MixedTeam: robot {r!r}'s model must be a robot "
                                       f"model, got {m!r}")
        distinct: list[Any] = []
        rows: list[list[int]] = []
        for i, m in enumerate(models):
            for j, d in enumerate(distinct):
                if type(d) is type(m) and d == m:
                    rows[j].append(i)
                    break
            else:
                distinct.append(m)
                rows.append([i])
        object.__setattr__(self, "robots", robots)
        object.__setattr__(self, "models", models)
        object.__setattr__(self, "groups", tuple(
            (m, np.array(r, dtype=np.intp)) for m, r in zip(distinct, rows)))

    @classmethod
    def of(cls, robots: Sequence[str], models: Mapping[str, Any]) -> MixedTeam:
        """The team of ``robots`` (row order) from a mapping of robot name to model.

        Raises
        ------
        InvalidInputError
            The mapping misses a robot or names one that is not in the team.
        """
        robots = tuple(robots)
        unknown = [r for r in models if r not in robots]
        if unknown:
            raise InvalidInputError(f"Scenario.robot names unknown robot {unknown[0]!r}; "
                                    f"robots are {list(robots)}")
        missing = [r for r in robots if r not in models]
        if missing:
            raise InvalidInputError(f"Scenario.robot has no model for robot {missing[0]!r}"
                                    + (f" (and {len(missing) - 1} more)" if len(missing) > 1
                                       else "") + ": give one model per robot, or one model "
                                    "for all")
        return cls(robots, tuple(models[r] for r in robots))

    @classmethod
    def concat(cls, parts: Sequence[tuple[Any, int]], names: Sequence[str]) -> MixedTeam:
        """The robots of several teams stacked, named ``names`` (the batch simulator's).

        ``parts``: ``(model, n)`` per team, a mixed team or one model for its ``n`` robots.
        """
        models: list[Any] = []
        for team, n in parts:
            models.extend(team.models if isinstance(team, MixedTeam) else [team] * n)
        return cls(tuple(names), tuple(models))

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, MixedTeam) and self.robots == other.robots
                and len(self.models) == len(other.models)
                and all(type(a) is type(b) and a == b for a, b in zip(self.models, other.models)))

    def __hash__(self) -> int:
        return hash(self.robots)

    @property
    def max_speed(self) -> float:
        """The largest speed limit of the team [m/s]."""
        return max(float(m.max_speed) for m, _ in self.groups)

    @property
    def substep(self) -> float | None:
        """The shortest low-level loop period of the team's models [s] (None: none has one)."""
        steps = [float(s) for m, _ in self.groups
                 if isinstance(s := getattr(m, "substep", None), (int, float)) and s > 0]
        return min(steps) if steps else None

    @property
    def state_names(self) -> tuple[str, ...]:
        """The union of the models' state columns (``x, y`` first)."""
        return _union([m.state_names for m, _ in self.groups])

    @property
    def input_names(self) -> tuple[str, ...]:
        """The union of the models' input columns."""
        return _union([m.input_names for m, _ in self.groups])

    @property
    def kinematics(self) -> tuple[Kinematics | None, ...]:
        """Each robot's :class:`~qpformation.model.robots.Kinematics` (None: not given)."""
        return tuple(kinematics_of(m) for m in self.models)

    def _columns(self, names: tuple[str, ...], own: tuple[str, ...]) -> IntArray:
        return np.array([names.index(c) for c in own], dtype=np.intp)

    def initial_state(self, positions: FloatArray, headings: FloatArray | None = None
                      ) -> FloatArray:
        """The state (n, s): each group's from its model, a heading column for every robot."""
        q = np.asarray(positions, dtype=float)
        names = self.state_names
        out = np.zeros((len(q), len(names)))
        if "theta" in names and headings is not None:
            out[:, names.index("theta")] = np.asarray(headings, dtype=float)
        for model, rows in self.groups:
            cols = self._columns(names, model.state_names)
            sub = model.initial_state(q[rows], None if headings is None
                                      else np.asarray(headings, dtype=float)[rows])
            out[np.ix_(rows, cols)] = sub
        return out

    def step(self, state: FloatArray, u: FloatArray, dt: float,
             speed_factor: FloatArray) -> ModelStep:
        """Each group stepped by its own model on its rows; the columns merged."""
        u = checked_commands(self, state, u, dt)
        n = len(state)
        names, inputs_names = self.state_names, self.input_names
        new = np.array(state, dtype=float, copy=True)
        vel = np.zeros((n, 2))
        inputs = np.full((n, len(inputs_names)), np.nan)
        limited = np.zeros(n, dtype=bool)
        f = np.asarray(speed_factor, dtype=float)
        for model, rows in self.groups:
            cols = self._columns(names, model.state_names)
            st = model.step(state[np.ix_(rows, cols)], u[rows], dt, f[rows])
            new[np.ix_(rows, cols)] = st.state
            vel[rows] = st.velocity
            inputs[np.ix_(rows, self._columns(inputs_names, model.input_names))] = st.inputs
            limited[rows] = st.limited
        return ModelStep(new, vel, inputs, limited)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description: each robot's model."""
        return {"type": "MixedTeam",
                "robots": {r: m.to_dict() for r, m in zip(self.robots, self.models)}}


def per_robot(model: Any, n: int) -> tuple[Any, ...]:
    """The model of each of ``n`` robots: a mixed team's own, else ``model`` for all."""
    if isinstance(model, MixedTeam):
        return model.models
    return (model,) * n
