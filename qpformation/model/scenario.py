"""A scenario: the two graphs, initial positions, robot model, faults and timing.

:class:`Scenario` validates everything once (graphs, names, condition (1), timing)
and compiles it into a :class:`Network` of index arrays, which is all the
controllers and the simulator look at: robot names map to rows once, here.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from .. import limits
from ..errors import (
    ConditionOneError,
    CriticalBandWarning,
    CriticalSetpointWarning,
    GraphError,
    InvalidInputError,
    InvalidTypeError,
    UnsafeStartWarning,
)
from .collisions import Collisions
from .constraints import RangeConstraint
from .faults import Fault
from .graphs import ConstraintGraph, FormationGraph
from .mixed import MixedTeam
from .network import Network
from .robots import RobotModel, SingleIntegrator
from .sensing import PerfectSensing, Sensing
from .world import NavigationFunction, SphereWorld

__all__ = ["Scenario", "check_band"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]




def _as_positions(initial: Any, field_name: str) -> dict[str, tuple[float, float]]:
    if not isinstance(initial, Mapping):
        raise InvalidTypeError(f"Scenario.{field_name} must map robot names to points, "
                               f"got {type(initial).__name__}")
    return {v.name(r, f"Scenario.{field_name} key"): v.point(p, f"Scenario.{field_name}[{r!r}]")
            for r, p in initial.items()}


@v.checked_arguments
@dataclass(frozen=True)
class Scenario:
    """Everything a run needs but the controller.

    Parameters
    ----------
    formation : FormationGraph or sequence of FormationGraph
        ``G_f``: one formation tree, or several (teams, each with its own lead and
        goal; a robot alone is a tree without edges). Condition (1) and the modes are
        per tree, as in the paper; every robot is in exactly one tree.
    constraints : ConstraintGraph
        ``G_c``.
    initial : mapping of robot name to (x, y)
        Initial reference-point positions [m]; its key order is the row order of
        every array of the run.
    robot : RobotModel or mapping of robot name to RobotModel, default ``SingleIntegrator(0.2)``
        The robots' model: one for every robot, or one per robot (a mixed team of
        different models and speed limits, kept as a :class:`~qpformation.MixedTeam`,
        the robot model the field then holds; the mapping must name every robot and no
        other; ``MixedTeam.of(robots, mapping)`` is the same, typed as a model).
    faults : sequence of Fault
        Faults injected by the simulator.
    duration : float
        Simulated time [s].
    dt : float
        Control period [s] (sample-and-hold).
    headings : mapping of robot name to float, optional
        Initial headings [rad] for models that have one (default 0).
    sensing : object, optional
        What the robots sense of each other (:mod:`qpformation.sensing`); default
        perfect and instantaneous.
    name : str
        A label for tables and figures.
    world : SphereWorld or NavigationFunction, optional
        A sphere world: the lead's potential becomes the world's navigation function
        to the formation's goal (ref. [9]; κ = :data:`~qpformation.DEFAULT_KAPPA`, or
        the one of a :class:`~qpformation.NavigationFunction` given here), for every
        law. Obstacles bind only the lead's potential; add
        :class:`~qpformation.ObstacleConstraint` edges to keep the followers out.
        One tree only.
    collisions : Collisions, optional
        Every pair of robots kept at least ``min_distance`` apart, the pairs found
        each step by the controller (``docs/design.md``, *Collisions between every
        pair*); kept by ``QPSafetyFilter(safety="sampled")`` and ``OrcaController``,
        refused by the controllers that cannot keep them.

    Raises
    ------
    QPFormationError
        On any malformed field; the message names it. Set-points that violate
        condition (1) raise :class:`ConditionOneError` naming the edge and distance.
        A run over the budget of :mod:`qpformation.limits` (control steps, model
        sub-steps, memory of the result or of the sensing latency buffer) raises
        :class:`ResourceLimitError` with the size asked for and the limit.

    InvalidInputError
        A robot starts inside an obstacle of the world or of an
        :class:`~qpformation.ObstacleConstraint`, or within the distance of a
        :class:`~qpformation.CollisionConstraint`; the message names the robot.
    CollisionStartError
        Two robots start within ``collisions.min_distance``; the message names them.

    Warns
    -----
    UnsafeStartWarning
        A robot starts inside the unsafe region (allowed: the UNSAFE law brings it back).
    CriticalSetpointWarning
        A set-point lies in a critical region (allowed, but the equilibrium is not clean).
    CriticalBandWarning
        A critical band is thinner than one control period's travel
        (:func:`qpformation.guards.check_band`).

    Examples
    --------
    >>> import qpformation as qf
    >>> f = qf.FormationGraph(lead="A", goal=(0.0, 5.0), edges=[("A", "B", (0.0, -1.0))])
    >>> scenario = qf.Scenario(formation=f,
    ...                        constraints=[qf.RangeConstraint("B", "A", radius=1.6,
    ...                                                        critical_radius=1.3)],
    ...                        initial={"A": (0.0, 0.0), "B": (0.0, -1.0)}, duration=10.0)
    >>> scenario.robots, scenario.steps
    (('A', 'B'), 200)
    """

    formation: FormationGraph | Sequence[FormationGraph]
    constraints: ConstraintGraph
    initial: Mapping[str, tuple[float, float]]
    robot: RobotModel = field(default_factory=SingleIntegrator)
    faults: Sequence[Fault] = ()
    duration: float = 45.0
    dt: float = 0.05
    headings: Mapping[str, float] | None = None
    sensing: Any = None
    name: str = "scenario"
    world: Any = None
    collisions: Collisions | None = None
    network: Network = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        trees = self._trees()
        if self.collisions is not None and not isinstance(self.collisions, Collisions):
            raise InvalidTypeError(f"Scenario.collisions must be a Collisions, "
                                   f"got {type(self.collisions).__name__}")
        cg = self.constraints
        if isinstance(cg, (list, tuple)):
            cg = ConstraintGraph(tuple(cg))
            object.__setattr__(self, "constraints", cg)
        if not isinstance(cg, ConstraintGraph):
            raise InvalidTypeError(f"Scenario.constraints must be a ConstraintGraph, "
                                   f"got {type(cg).__name__}")
        init = _as_positions(self.initial, "initial")
        object.__setattr__(self, "initial", init)
        object.__setattr__(self, "robot", _team_model(self.robot, tuple(init)))
        dt = v.real(self.dt, "Scenario.dt", positive=True)
        duration = v.real(self.duration, "Scenario.duration", positive=True)
        if dt > duration:
            raise InvalidInputError(f"Scenario.dt ({dt}) must not exceed duration ({duration})")
        # robots: every robot in G_f, with an initial position; G_c names only those
        f_robots: set[str] = set()
        for k, tree in enumerate(trees):
            twice = sorted(f_robots & set(tree.robots))
            if twice:
                raise GraphError(f"robot {twice[0]!r} is in two formation trees (tree {k} "
                                 "and an earlier one): every robot is in exactly one")
            f_robots |= set(tree.robots)
        for r in init:
            if r not in f_robots:
                where = "the constraint graph only" if r in cg.robots else "no graph"
                raise GraphError(f"robot {r!r} is in {where}: every robot must be in the "
                                 "formation control graph")
        for r in sorted(f_robots):
            if r not in init:
                raise InvalidInputError(f"Scenario.initial has no position for robot {r!r}")
        for c in cg:
            for role in ("source", "target"):
                r = getattr(c, role)
                if r not in init:
                    raise GraphError(f"constraint {c.label}: unknown robot {r!r} ({role}); "
                                     f"robots are {list(init)}")
        if isinstance(self.faults, (Fault, str, bytes)) or not isinstance(self.faults, Iterable):
            hint = (f"; wrap it in a list: faults=[{self.faults!r}]"
                    if isinstance(self.faults, Fault) else "")
            raise InvalidTypeError(f"Scenario.faults must be a list of faults, got "
                                   f"{type(self.faults).__name__}{hint}")
        faults = tuple(self.faults)
        for f in faults:
            if not isinstance(f, Fault):
                raise InvalidTypeError(f"Scenario.faults: {f!r} is not a Fault")
            if f.robot not in init:
                raise InvalidInputError(f"{type(f).__name__} names unknown robot {f.robot!r}; "
                                        f"robots are {list(init)}")
        object.__setattr__(self, "faults", faults)
        if self.headings is not None:
            if not isinstance(self.headings, Mapping):
                raise InvalidTypeError(f"Scenario.headings must map robot names to headings "
                                       f"[rad], got {type(self.headings).__name__}")
            hd = {}
            for r, h in dict(self.headings).items():
                if r not in init:
                    raise InvalidInputError(f"Scenario.headings names unknown robot {r!r}")
                hd[r] = v.real(h, f"Scenario.headings[{r!r}]")
            object.__setattr__(self, "headings", hd)
        if not isinstance(self.name, str):
            raise InvalidTypeError(f"Scenario.name must be a str, got {self.name!r}")
        if self.sensing is not None and not isinstance(self.sensing, (PerfectSensing, Sensing)) \
                and not callable(getattr(self.sensing, "make", None)):
            raise InvalidTypeError(f"Scenario.sensing must be a sensing model such as "
                                   f"qf.Sensing(...), got {self.sensing!r}")
        nav = self._navigation(init)
        net = Network.compile(list(init), trees, cg, self.robot, nav, self.collisions)
        object.__setattr__(self, "network", net)
        limits.check_scenario(self)
        self._check_condition_one()
        self._check_start()
        if self.collisions is not None:
            self.collisions.check_start(self.initial_positions(), net.robots)
        check_band(self, stacklevel=4)

    def _trees(self) -> tuple[FormationGraph, ...]:
        """``formation`` as a tuple of trees (one or more), checked."""
        f = self.formation
        if isinstance(f, FormationGraph):
            return (f,)
        if isinstance(f, (list, tuple)) and f:
            for k, tree in enumerate(f):
                if not isinstance(tree, FormationGraph):
                    raise InvalidTypeError(f"Scenario.formation[{k}] must be a "
                                           f"FormationGraph, got {type(tree).__name__}")
            object.__setattr__(self, "formation", tuple(f))
            return tuple(f)
        raise InvalidTypeError(f"Scenario.formation must be a FormationGraph or a non-empty "
                               f"list of them, got {f!r}")

    @property
    def trees(self) -> tuple[FormationGraph, ...]:
        """The formation trees (one per team), in the order given."""
        f = self.formation
        return (f,) if isinstance(f, FormationGraph) else tuple(f)

    def setpoints(self) -> dict[str, Any]:
        """Every robot's set-point (2,) [m] with each lead at its goal (condition (1))."""
        out: dict[str, Any] = {}
        for tree in self.trees:
            out.update(tree.setpoints())
        return out

    def _navigation(self, init: Mapping[str, tuple[float, float]]) -> Any:
        """The lead's navigation function of ``world`` (None without one), checked."""
        w = self.world
        if w is None:
            return None
        if not isinstance(self.formation, FormationGraph):
            raise InvalidInputError("Scenario.world takes one formation tree: the world's "
                                    "navigation function is to one goal")
        if isinstance(w, SphereWorld):
            nav = NavigationFunction(w, self.formation.goal)
        elif isinstance(w, NavigationFunction):
            nav = w
            if tuple(nav.goal) != tuple(self.formation.goal):
                raise InvalidInputError(
                    f"Scenario.world: the navigation function's goal {nav.goal} is not the "
                    f"formation's goal {tuple(self.formation.goal)}")
        else:
            raise InvalidTypeError(f"Scenario.world must be a SphereWorld or a "
                                   f"NavigationFunction, got {type(w).__name__}")
        q = np.array(list(init.values()), dtype=float)
        out = np.flatnonzero(~nav.world.is_free(q))
        if len(out):
            r = list(init)[int(out[0])]
            raise InvalidInputError(
                f"robot {r!r} starts at {init[r]}, outside the free space of world "
                f"{nav.world.name!r} (inside an obstacle or outside the bounds)")
        nav.check()
        return nav

    def _check_condition_one(self) -> None:
        """Condition (1): the set-points, with the lead at its goal, keep every constraint."""
        net = self.network
        sp = self.setpoints()
        q = np.array([sp[r] for r in net.robots])
        g = net.constraint_values(q)
        dists = np.linalg.norm(q[net.target] - q[net.source], axis=1)
        bad = np.flatnonzero(g >= 0)
        if len(bad):
            e = int(bad[0])
            more = f" (and {len(bad) - 1} more edges)" if len(bad) > 1 else ""
            apart = (f"the robots are {dists[e]:.3f} m apart and "
                     if isinstance(net.constraints[e], RangeConstraint) else "")
            raise ConditionOneError(
                f"set-points violate condition (1) on constraint {net.constraints[e].label}: "
                f"at the formation set-points (lead at its goal) {apart}g = {g[e]:.4g} >= 0"
                f"{more}; move the offsets so the set-points keep it")
        crit = np.flatnonzero(g >= net.delta)
        if len(crit):
            e = int(crit[0])
            more = f" (and {len(crit) - 1} more edges)" if len(crit) > 1 else ""
            apart = (f"distance {dists[e]:.3f} m, "
                     if isinstance(net.constraints[e], RangeConstraint) else "")
            warnings.warn(
                f"set-point of constraint {net.constraints[e].label} is in the critical region "
                f"({apart}g = {g[e]:.4g} >= δ = {net.delta[e]:.4g}){more}: the equilibrium "
                "is not strictly safe", CriticalSetpointWarning, stacklevel=4)

    def _check_start(self) -> None:
        g = self.network.constraint_values(self.initial_positions())
        hard = [e for e in np.flatnonzero(g >= 0) if self.network.constraints[e].hard_start]
        if hard:
            c = self.network.constraints[int(hard[0])]
            more = f" (and {len(hard) - 1} more edges)" if len(hard) > 1 else ""
            raise InvalidInputError(
                f"robot {c.target!r} starts inside constraint {c.label} (g = "
                f"{g[hard[0]]:.4g} >= 0){more}: a robot cannot start inside an obstacle or "
                "closer to another than the collision distance")
        bad = np.flatnonzero(g >= 0)
        if len(bad):
            c = self.network.constraints[int(bad[0])]
            more = f" (and {len(bad) - 1} more edges)" if len(bad) > 1 else ""
            warnings.warn(f"robot {c.target!r} starts in the unsafe region of constraint "
                          f"{c.label} (g = {g[bad[0]]:.4g}){more}; the UNSAFE law (eq. 4) "
                          "brings it back", UnsafeStartWarning, stacklevel=4)

    @property
    def robots(self) -> tuple[str, ...]:
        """Robot names in row order."""
        return self.network.robots

    @property
    def steps(self) -> int:
        """Number of control periods, ``round(duration / dt)``."""
        return int(round(self.duration / self.dt))

    def initial_positions(self) -> FloatArray:
        """Initial positions (n, 2) [m] in row order."""
        return np.array([self.initial[r] for r in self.network.robots], dtype=float)

    def initial_headings(self) -> FloatArray:
        """Initial headings (n,) [rad] in row order (0 where not given)."""
        h = self.headings or {}
        return np.array([h.get(r, 0.0) for r in self.network.robots], dtype=float)

    @v.checked_arguments
    def replace(self, **changes: Any) -> Scenario:
        """A copy with some fields changed (validated again).

        Raises
        ------
        InvalidTypeError
            A keyword that is not a field of :class:`Scenario`.
        """
        kw = {f: getattr(self, f) for f in ("formation", "constraints", "initial", "robot",
                                             "faults", "duration", "dt", "headings",
                                             "sensing", "name", "world",
                                             "collisions")}
        unknown = sorted(set(changes) - set(kw))
        if unknown:
            raise InvalidTypeError(f"Scenario.replace: unknown field {unknown[0]!r}; the fields "
                                   f"are {sorted(kw)}")
        kw.update(changes)
        return Scenario(**kw)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description of the scenario (user functions are not serialised)."""
        return {
            "name": self.name,
            "formation": (self.formation.to_dict() if isinstance(self.formation, FormationGraph)
                          else [t.to_dict() for t in self.trees]),
            "constraints": [c.to_dict() for c in self.constraints],
            "initial": {r: list(p) for r, p in self.initial.items()},
            "robot": self.robot.to_dict(),
            "faults": [f.to_dict() for f in self.faults],
            "duration": self.duration, "dt": self.dt,
            "headings": None if self.headings is None else dict(self.headings),
            "sensing": None if self.sensing is None else getattr(
                self.sensing, "to_dict", lambda: repr(self.sensing))(),
            **({} if self.world is None else {"world": self._world_dict()}),
            **({} if self.collisions is None else {"collisions": self.collisions.to_dict()}),
        }

    def _world_dict(self) -> dict[str, Any]:
        nav = self.network.navigation[0]
        return {**nav.world.to_dict(), "kappa": nav.kappa}




def _team_model(robot: Any, robots: tuple[str, ...]) -> Any:
    """``Scenario.robot`` checked: one model, or a :class:`MixedTeam` in row order."""
    if isinstance(robot, MixedTeam):
        if robot.robots == robots:
            return robot
        return MixedTeam.of(robots, dict(zip(robot.robots, robot.models)))
    if isinstance(robot, Mapping):
        for r, m in robot.items():
            if not isinstance(m, RobotModel) or isinstance(m, MixedTeam):
                raise InvalidTypeError(f"Scenario.robot[{r!r}] must be a robot model, "
                                       f"got {m!r}")
        return MixedTeam.of(robots, robot)
    if not isinstance(robot, RobotModel):
        raise InvalidTypeError(f"Scenario.robot must be a robot model or a mapping of robot "
                               f"name to robot model, got {robot!r}")
    return robot


def check_band(scenario: Scenario, stacklevel: int = 2) -> None:
    """Warn if a constraint's critical band is thinner than one control period's travel.

    In one period ``dt`` [s] each robot moves at most ``max_speed·dt`` [m], so the
    two robots of an edge change their distance by at most ``2·max_speed·dt``. For
    a :class:`~qpformation.RangeConstraint` the band is ``radius − critical_radius``
    [m]; for any other constraint the change of ``g`` in one period is estimated to
    first order, ``(‖∂g/∂q_source‖ + ‖∂g/∂q_target‖)·max_speed·dt``, from the
    gradients at the formation set-points and at the start, and compared with
    ``|δ|``.

    Warns
    -----
    CriticalBandWarning
        Naming the first such edge, its band and the travel (and how many more).
    """
    net = scenario.network
    if net.m == 0:
        return
    travel = net.max_speed * scenario.dt
    step = f"2 × max_speed {net.max_speed:g} m/s × dt {scenario.dt:g} s = {2 * travel:.4g} m"
    thin: list[tuple[int, str]] = []
    general: list[int] = []
    for e, c in enumerate(net.constraints):
        if isinstance(c, RangeConstraint):
            band = c.radius - c.critical_radius
            if band <= 2 * travel:
                thin.append((e, f"its critical band (radius {c.radius:g} m − critical_radius "
                                f"{c.critical_radius:.10g} m = {band:.4g} m) is not wider than "
                                f"what its robots travel in one step ({step})"))
        else:
            general.append(e)
    if general:
        sp = scenario.setpoints()
        rows = np.array(general)
        change = np.zeros(len(rows))
        for q in (np.array([sp[r] for r in net.robots]), scenario.initial_positions()):
            _, gs, gt = net.evaluate(q[net.source], q[net.target])
            change = np.maximum(change, (np.linalg.norm(gs[rows], axis=1)
                                         + np.linalg.norm(gt[rows], axis=1)) * travel)
        for e, dg in zip(general, change):
            if abs(net.delta[e]) <= dg:
                thin.append((int(e), f"its critical band |δ| = {abs(net.delta[e]):.4g} is not "
                                     f"wider than the change of g in one step, about {dg:.4g} "
                                     f"(‖∇g‖ × max_speed {net.max_speed:g} m/s × dt "
                                     f"{scenario.dt:g} s, at the set-points)"))
    if thin:
        thin.sort()
        e, why = thin[0]
        more = f" (and {len(thin) - 1} more edges)" if len(thin) > 1 else ""
        warnings.warn(f"constraint {net.constraints[e].label}: {why}{more}; a robot can cross "
                      "from SAFE to UNSAFE between two samples without the CRITICAL law "
                      "acting: use a smaller dt or a wider band", CriticalBandWarning,
                      stacklevel=stacklevel)
