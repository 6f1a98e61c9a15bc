"""The paper's scenarios and random formations.

- :func:`paper_line`: the §VI experiment (Figs. 5–7).
- :func:`paper_fig1`: the five-robot graphs of Fig. 1.
- :func:`random_tree`: random tree formations with range constraints on the tree edges.
- Crowds (several teams, every pair kept apart by :class:`~qpformation.Collisions`):
  :func:`circle_swap`, :func:`crossing`, :func:`room`, :func:`formations_passing`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import _validate as v
from .. import limits
from ..errors import InvalidInputError, InvalidTypeError, ResourceLimitError
from .cars import CarLike, Unicycle
from .collisions import Collisions
from .constraints import Constraint, RangeConstraint
from .faults import Fail, Fault, Slow, Stop
from .graphs import ConstraintGraph, FormationGraph
from .obstacles import ObstacleConstraint
from .robots import RobotModel, SingleIntegrator
from .scenario import Scenario
from .sensing import Sensing

__all__ = ["circle_swap", "crossing", "formations_passing", "paper_fig1", "paper_line",
           "random_faulted_tree", "random_tree", "room"]


def paper_line(*, n: int = 3, spacing: float = 1.0, goal: Sequence[float] = (0.0, 6.0),
               radius: float = 1.6, critical_radius: float = 1.3, max_speed: float = 0.2,
               robot: RobotModel | str | None = None, stop_robot: str | None = "R3",
               stop_start: float = 15.0, stop_duration: float = 7.0,
               faults: Sequence[Fault] | None = None, duration: float = 45.0,
               dt: float = 0.05, **kwargs: Any) -> Scenario:
    """The §VI experiment: robots in a line, each keeping its follower in sight.

    ``R1`` (lead) → ``R2`` → ``R3`` in ``G_f`` with offsets ``(0, −spacing)``; in
    ``G_c`` each robot keeps its follower within ``radius`` (``RangeConstraint(R_{i+1},
    R_i)``: the target is the leader). The robots start at their set-points below the
    origin, and ``stop_robot`` is stopped at ``stop_start`` for ``stop_duration``.
    The gain (1.0 s⁻¹ in the paper's reading) belongs to the controller.

    Parameters
    ----------
    n : int
        Number of robots (3 in the paper).
    spacing : float
        Distance between consecutive robots [m].
    goal : (float, float)
        The lead's goal [m].
    radius, critical_radius : float
        Range constraint radius and critical radius [m] (1.6 and 1.3 m).
    max_speed : float
        Speed limit [m/s] of the default single-integrator robot.
    robot : RobotModel or {"point", "unicycle", "car"}, optional
        The robot model (default ``SingleIntegrator(max_speed)``). ``"car"`` is
        ``CarLike(wheelbase=0.3, reference_distance=0.15, max_speed=max_speed,
        max_steering_angle=0.6)``: a small car of 0.3 m wheelbase steered up to
        0.6 rad (34°), driven through the point 0.15 m ahead of its rear axle.
        ``"unicycle"`` is ``Unicycle(reference_distance=0.15, max_speed=max_speed,
        max_turn_rate=1.0)`` (1 rad/s). With a model that has a heading, every
        robot starts heading along the line towards the goal side (``+y``,
        ``π/2`` rad) unless ``headings`` is given.
    stop_robot : str or None
        The robot that is stopped (None: no stop).
    stop_start, stop_duration : float
        When and how long it is stopped [s].
    faults : sequence of Fault, optional
        Replace the stop by these faults.
    duration, dt : float
        Simulated time and control period [s].

    Examples
    --------
    >>> import qpformation as qf
    >>> s = qf.scenarios.paper_line()
    >>> s.robots, s.duration, [(f.robot, f.start, f.end) for f in s.faults]
    (('R1', 'R2', 'R3'), 45.0, [('R3', 15.0, 22.0)])
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise InvalidInputError(f"paper_line: n must be an integer >= 2, got {n!r}")
    limits.check_team("paper_line", n, n - 1, duration, dt)   # before a name is made
    _passed_on("paper_line", kwargs)
    v.real(spacing, "paper_line: spacing", positive=True)
    names = [f"R{i + 1}" for i in range(n)]
    formation = FormationGraph(
        lead=names[0], goal=tuple(goal),  # type: ignore[arg-type]
        edges=tuple((names[i], names[i + 1], (0.0, -spacing)) for i in range(n - 1)))
    constraints = ConstraintGraph(tuple(
        RangeConstraint(names[i + 1], names[i], radius=radius, critical_radius=critical_radius)
        for i in range(n - 1)))
    if faults is None:
        faults = [] if stop_robot is None else [Stop(stop_robot, stop_start, stop_duration)]
    model = _robot_model(robot, max_speed)
    if "theta" in model.state_names and kwargs.get("headings") is None:
        kwargs["headings"] = {r: math.pi / 2 for r in names}
    default_name = "paper_line" if not isinstance(robot, str) else f"paper_line_{robot}"
    return Scenario(formation=formation, constraints=constraints,
                    initial={r: (0.0, -spacing * i) for i, r in enumerate(names)},
                    robot=model, faults=tuple(faults),
                    duration=duration, dt=dt, name=kwargs.pop("name", default_name), **kwargs)


_ROBOTS = ("point", "unicycle", "car")
_PASSED_ON = ("headings", "sensing", "name")


def _passed_on(function: str, kwargs: dict[str, Any]) -> None:
    """Refuse a keyword that the generator does not pass on to :class:`Scenario`."""
    unknown = sorted(set(kwargs) - set(_PASSED_ON))
    if unknown:
        raise InvalidTypeError(f"{function}: unknown keyword {unknown[0]!r}; besides its own it "
                               f"passes on {list(_PASSED_ON)} to Scenario")


def _robot_model(robot: RobotModel | str | None, max_speed: float) -> RobotModel:
    """The model named by ``robot`` (see :func:`paper_line`), or ``robot`` itself."""
    if robot is None or robot == "point":
        return SingleIntegrator(max_speed)
    if robot == "car":
        return CarLike(wheelbase=0.3, reference_distance=0.15, max_speed=max_speed,
                       max_steering_angle=0.6)
    if robot == "unicycle":
        return Unicycle(reference_distance=0.15, max_speed=max_speed, max_turn_rate=1.0)
    if isinstance(robot, str):
        raise InvalidInputError(f"paper_line: unknown robot {robot!r}; give a RobotModel or "
                                f"one of {list(_ROBOTS)}")
    return robot


def paper_fig1(*, goal: Sequence[float] = (4.0, 6.0), radius: float = 1.6,
               critical_radius: float = 1.3, max_speed: float = 0.2,
               robot: RobotModel | None = None, faults: Sequence[Fault] = (),
               duration: float = 60.0, dt: float = 0.05, **kwargs: Any) -> Scenario:
    """The five-robot graphs of Fig. 1.

    ``G_f`` (Fig. 1a): ``R3`` is the lead; ``R1`` follows ``R3``; ``R2`` and ``R4``
    follow ``R1``; ``R5``, a terminal follower, follows ``R3`` (the figure's leader of
    ``R5`` is not legible in the text; we read it as ``R3``, which keeps it in
    ``G_c``). ``G_c`` (Fig. 1b): ``R3`` keeps ``R1`` and ``R5``; ``R2`` and ``R4`` keep
    each other; ``R5`` keeps ``R4``. Set-points (offsets from the leader): ``R1``
    (0, −1), ``R2`` (−0.6, −0.8), ``R4`` (0.6, −0.8), ``R5`` (0.9, −0.8): every
    constrained pair is 1.0–1.2 m apart, inside the 1.3 m critical radius, so
    condition (1) holds strictly. The robots start at their set-points with ``R3``
    at the origin.

    Examples
    --------
    >>> import qpformation as qf
    >>> s = qf.scenarios.paper_fig1()
    >>> s.robots, s.formation.lead
    (('R1', 'R2', 'R3', 'R4', 'R5'), 'R3')
    """
    _passed_on("paper_fig1", kwargs)
    formation = FormationGraph(lead="R3", goal=tuple(goal), edges=(  # type: ignore[arg-type]
        ("R3", "R1", (0.0, -1.0)), ("R1", "R2", (-0.6, -0.8)), ("R1", "R4", (0.6, -0.8)),
        ("R3", "R5", (0.9, -0.8))))
    kw = dict(radius=radius, critical_radius=critical_radius)
    constraints = ConstraintGraph((
        RangeConstraint("R1", "R3", **kw), RangeConstraint("R5", "R3", **kw),
        RangeConstraint("R4", "R2", **kw), RangeConstraint("R2", "R4", **kw),
        RangeConstraint("R4", "R5", **kw)))
    sp = formation.setpoints((0.0, 0.0))
    initial = {r: tuple(sp[r]) for r in ("R1", "R2", "R3", "R4", "R5")}
    return Scenario(formation=formation, constraints=constraints, initial=initial,
                    robot=robot or SingleIntegrator(max_speed), faults=tuple(faults),
                    duration=duration, dt=dt, name=kwargs.pop("name", "paper_fig1"), **kwargs)


def random_tree(n: int, *, seed: int = 0, spacing: float = 1.0, radius: float = 1.6,
                critical_radius: float = 1.3, both_directions: bool = False,
                goal_distance: float = 10.0, max_speed: float = 0.2,
                robot: RobotModel | None = None, faults: Sequence[Fault] = (),
                jitter: float = 0.0, min_separation: float = 0.0, duration: float = 60.0,
                dt: float = 0.05, **kwargs: Any) -> Scenario:
    """A random tree formation with a range constraint on every tree edge.

    Robot ``R{k}`` (``k >= 1``) follows a uniformly drawn earlier robot at offset
    ``spacing`` in a random direction of the half-plane behind the direction of
    travel. Each tree edge carries ``RangeConstraint(follower, leader)`` (the leader
    keeps its follower, as in §VI), and also ``RangeConstraint(leader, follower)``
    when ``both_directions``. The robots start at their set-points (plus uniform
    ``jitter`` [m]), with the lead at the origin and its goal ``goal_distance`` [m]
    away in a random direction. With ``min_separation > 0`` a robot whose set-point
    falls closer than that to an earlier robot's draws its leader and direction again
    (after every first draw, so ``min_separation = 0`` draws what it always drew).

    Parameters
    ----------
    n : int
        Number of robots (>= 1).
    seed : int
        Seed (>= 0) of the generator; the same seed gives the same formation.
    spacing : float
        Distance [m] > 0 of each follower's set-point from its leader's.
    radius, critical_radius : float
        Range constraint radius and critical radius [m].
    both_directions : bool
        Also constrain each follower by its leader.
    goal_distance : float
        Distance [m] >= 0 of the lead's goal from the origin.
    max_speed : float
        Speed limit [m/s] of the default single-integrator robot.
    robot : RobotModel, optional
        The robot model (default ``SingleIntegrator(max_speed)``).
    faults : sequence of Fault
        Faults of the run.
    jitter : float
        Half-width [m] >= 0 of the uniform perturbation of the start positions.
    min_separation : float
        Least distance [m] >= 0 between any two set-points (0: none), so that
        collision constraints of that size can hold at the set-points. Must be below
        ``spacing``.
    duration, dt : float
        Simulated time and control period [s].

    Raises
    ------
    InvalidInputError
        A count, seed or length out of range, or a ``min_separation`` that 1,000
        draws of a robot could not keep; the message names the argument.

    Examples
    --------
    >>> import qpformation as qf
    >>> s = qf.scenarios.random_tree(8, seed=3)
    >>> len(s.robots), len(s.constraints)
    (8, 7)
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InvalidInputError(f"random_tree: n must be an integer >= 1, got {n!r}")
    n = int(n)
    _passed_on("random_tree", kwargs)
    limits.check_team("random_tree", n, (n - 1) * (2 if both_directions else 1), duration, dt)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidInputError(f"random_tree: seed must be an integer >= 0, got {seed!r}")
    v.real(spacing, "random_tree: spacing", positive=True)
    v.real(goal_distance, "random_tree: goal_distance", nonnegative=True)
    v.real(jitter, "random_tree: jitter", nonnegative=True)
    sep = v.real(min_separation, "random_tree: min_separation", nonnegative=True)
    if sep >= spacing:
        raise InvalidInputError(f"random_tree: min_separation ({sep}) must be smaller than "
                                f"spacing ({spacing}): a follower is spacing from its leader")
    rng = np.random.default_rng(seed)
    names = [f"R{k}" for k in range(n)]
    heading = rng.uniform(-math.pi, math.pi)
    direction = np.array([math.cos(heading), math.sin(heading)])
    parents = [int(rng.integers(0, k)) for k in range(1, n)]
    angles = heading + math.pi + rng.uniform(-math.pi / 2, math.pi / 2, size=n - 1)
    offsets = spacing * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    pos = np.zeros((n, 2))
    for k, p in enumerate(parents):
        pos[k + 1] = pos[p] + offsets[k]
        for _ in range(1000 if sep > 0 else 0):
            if np.min(np.linalg.norm(pos[:k + 1] - pos[k + 1], axis=1)) >= sep:
                break
            parents[k] = p = int(rng.integers(0, k + 1))            # draw it again
            ang = heading + math.pi + rng.uniform(-math.pi / 2, math.pi / 2)
            offsets[k] = spacing * np.array([math.cos(ang), math.sin(ang)])
            pos[k + 1] = pos[p] + offsets[k]
        else:
            if sep > 0:
                raise InvalidInputError(
                    f"random_tree: robot R{k + 1} found no set-point at least "
                    f"min_separation = {sep} m from the {k + 1} before it in 1000 draws "
                    f"(seed {seed}); lower min_separation")
    edges = tuple((names[p], names[k + 1], (float(offsets[k, 0]), float(offsets[k, 1])))
                  for k, p in enumerate(parents))
    formation = FormationGraph(lead=names[0], goal=tuple(goal_distance * direction), edges=edges)
    cons: list[Constraint] = []
    for a, b, _ in edges:
        cons.append(RangeConstraint(b, a, radius=radius, critical_radius=critical_radius))
        if both_directions:
            cons.append(RangeConstraint(a, b, radius=radius, critical_radius=critical_radius))
    if jitter:
        pos[1:] += rng.uniform(-jitter, jitter, size=(n - 1, 2))
    return Scenario(formation=formation, constraints=ConstraintGraph(tuple(cons)),
                    initial={r: (float(pos[k, 0]), float(pos[k, 1])) for k, r in enumerate(names)},
                    robot=robot or SingleIntegrator(max_speed), faults=tuple(faults),
                    duration=duration, dt=dt, name=kwargs.pop("name", f"random_tree_{n}_{seed}"),
                    **kwargs)


#: The fault kinds :func:`random_faulted_tree` draws from.
FAULT_KINDS = ("stop", "slow", "fail")


def _pair(value: Any, field: str) -> tuple[Any, Any]:
    """``value`` as a pair ``(low, high)`` of numbers, else raise naming ``field``."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) \
            or len(value) != 2:
        raise InvalidTypeError(f"{field} must be a pair (low, high), got {value!r}")
    low, high = (v.real(value[k], f"{field}[{k}]") for k in (0, 1))
    if low > high:
        raise InvalidInputError(f"{field} must be a range (low, high) with low <= high, got "
                                f"{tuple(value)!r}")
    return value[0], value[1]


def random_faulted_tree(n: int, *, seed: int = 0, fault_count: Sequence[int] = (1, 3),
                        kinds: Sequence[str] = FAULT_KINDS, fail_share: float = 0.25,
                        sensing_share: float = 0.0, noise_std: float = 0.01,
                        latency: float = 0.1, loss_probability: float = 0.1,
                        fault_window: Sequence[float] = (2.0, 30.0),
                        fault_duration: Sequence[float] = (2.0, 12.0),
                        spacing: float = 1.0, radius: float = 1.6,
                        critical_radius: float = 1.3, both_directions: bool = False,
                        goal_distance: float = 10.0, max_speed: float = 0.2,
                        robot: RobotModel | None = None, jitter: float = 0.0,
                        duration: float = 60.0, dt: float = 0.05, name: str | None = None
                        ) -> Scenario:
    """A :func:`random_tree` with random faults of every kind and, at random, imperfect sensing.

    From ``seed`` alone: the tree (as :func:`random_tree`), then a number of faults
    drawn uniformly in ``fault_count`` (inclusive), each on a uniformly drawn robot (the
    lead included); a fault is a permanent :class:`~qpformation.Fail` of a follower
    with probability ``fail_share`` (when ``"fail"`` is in ``kinds``), otherwise a
    :class:`~qpformation.Stop` or a :class:`~qpformation.Slow` (factor in
    [0.1, 0.7]) starting in ``fault_window`` [s] for ``fault_duration`` [s]. With
    probability ``sensing_share`` the scenario has
    ``Sensing(noise_std, latency, loss_probability)``.

    Parameters
    ----------
    n : int
        Number of robots (>= 2).
    seed : int
        Seed of the generator.
    fault_count : (int, int)
        Least and most faults per scenario.
    kinds : sequence of {"stop", "slow", "fail"}
        Fault kinds to draw from.
    fail_share : float
        Probability in [0, 1] that a fault is a permanent failure.
    sensing_share : float
        Probability in [0, 1] that the sensing is imperfect.
    noise_std, latency, loss_probability : float
        The imperfect sensing: [m], [s], probability.
    fault_window, fault_duration : (float, float)
        Ranges of the transient faults' start and length [s].
    spacing, radius, critical_radius, both_directions, goal_distance, max_speed, robot, \
jitter, duration, dt, name
        As :func:`random_tree` [m, m/s, s].

    Examples
    --------
    >>> import qpformation as qf
    >>> s = qf.scenarios.random_faulted_tree(8, seed=3, fault_count=(2, 2))
    >>> len(s.robots), len(s.faults)
    (8, 2)
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 2:
        raise InvalidInputError(f"random_faulted_tree: n must be an integer >= 2, got {n!r}")
    n = int(n)
    limits.check_team("random_faulted_tree", n, (n - 1) * (2 if both_directions else 1),
                      duration, dt)
    lo, hi = _pair(fault_count, "random_faulted_tree: fault_count")
    if any(isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, np.integer))
           for x in (lo, hi)):
        raise InvalidTypeError(f"random_faulted_tree: fault_count must be a pair of integers, "
                               f"got {fault_count!r}")
    lo, hi = int(lo), int(hi)
    if not 0 <= lo <= hi:
        raise InvalidInputError(f"random_faulted_tree: fault_count must be (least, most) "
                                f"with 0 <= least <= most, got {tuple(fault_count)!r}")
    if hi > limits.MAX_FAULTS:
        raise ResourceLimitError(f"random_faulted_tree: fault_count asks for up to {hi:,} "
                                 f"faults, over the limit of {limits.MAX_FAULTS:,} "
                                 "(qpformation.limits.MAX_FAULTS)")
    bad = [k for k in kinds if k not in FAULT_KINDS]
    if bad or not kinds:
        raise InvalidInputError(f"random_faulted_tree: kinds must be some of {FAULT_KINDS}, "
                                f"got {tuple(kinds)!r}")
    for field_name, p in (("fail_share", fail_share), ("sensing_share", sensing_share)):
        if not 0.0 <= v.real(p, f"random_faulted_tree: {field_name}") <= 1.0:
            raise InvalidInputError(
                f"random_faulted_tree: {field_name} must be in [0, 1], got {p}")
    w0, w1 = (float(x) for x in _pair(fault_window, "random_faulted_tree: fault_window"))
    d0, d1 = (float(x) for x in _pair(fault_duration, "random_faulted_tree: fault_duration"))
    rng = np.random.default_rng([int(seed), 7])
    names = [f"R{k}" for k in range(n)]
    drawn: list[Fault] = []
    transient = [k for k in kinds if k != "fail"]
    for _ in range(int(rng.integers(lo, hi + 1))):
        who = names[int(rng.integers(0, n))]
        start = float(rng.uniform(w0, w1))
        if "fail" in kinds and (not transient or rng.random() < fail_share):
            drawn.append(Fail(names[int(rng.integers(1, n))], at=round(start, 2)))
            continue
        kind = transient[int(rng.integers(0, len(transient)))]
        length = round(float(rng.uniform(d0, d1)), 2)
        if kind == "stop":
            drawn.append(Stop(who, start=round(start, 2), duration=length))
        else:
            drawn.append(Slow(who, start=round(start, 2), duration=length,
                              factor=round(float(rng.uniform(0.1, 0.7)), 2)))
    sensing = None
    if rng.random() < sensing_share:
        sensing = Sensing(noise_std=noise_std, latency=latency,
                          loss_probability=loss_probability)
    return random_tree(n, seed=seed, faults=drawn, sensing=sensing, spacing=spacing,
                       radius=radius, critical_radius=critical_radius,
                       both_directions=both_directions, goal_distance=goal_distance,
                       max_speed=max_speed, robot=robot, jitter=jitter, duration=duration,
                       dt=dt, name=name or f"random_faulted_tree_{n}_{seed}")


# --- crowds: several teams in one scenario, every pair kept apart (Collisions) -------------

def _count(value: Any, field: str, minimum: int) -> int:
    """An integer argument ``>= minimum``, else an error naming ``field``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise InvalidInputError(f"{field} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _crowd_duration(duration: float, travel: float, max_speed: float) -> float:
    """``duration`` [s], or (0: automatic) the straight-line travel time plus 60 s."""
    return float(duration) if duration > 0 else float(math.ceil(travel / max_speed) + 60.0)


def _collisions(min_distance: float, critical_distance: float, sidestep: float) -> Any:
    return Collisions(min_distance, critical_distance, sidestep=sidestep)


def circle_swap(*, n: int = 10, radius: float = 0.0, min_distance: float = 0.4,
                critical_distance: float = 0.6, sidestep: float = 1.75, max_speed: float = 1.0,
                duration: float = 0.0, dt: float = 0.05, **kwargs: Any) -> Scenario:
    """The antipodal circle swap: ``n`` robots on a circle, each to the opposite point.

    Each robot is a team of one (its own tree and goal); every pair is kept
    ``min_distance`` [m] apart (:class:`~qpformation.Collisions`, critical from
    ``critical_distance`` [m], ``sidestep`` [rad] the liveness rule). ``radius`` [m]
    (0: automatic) is at least 5 m and gives each robot ``1.5·min_distance`` of arc;
    ``duration`` [s] (0: automatic) is the diameter's travel at ``max_speed`` [m/s]
    plus 60 s.

    Examples
    --------
    >>> import qpformation as qf
    >>> len(qf.scenarios.circle_swap(n=6).trees)     # six teams of one
    6
    """
    _passed_on("circle_swap", kwargs)
    n = _count(n, "circle_swap: n", 2)
    R = float(radius) if radius > 0 else max(5.0, 1.5 * n * min_distance / (2 * math.pi))
    ang = 2 * np.pi * np.arange(n) / n
    names = [f"A{k}" for k in range(n)]
    initial = {nm: (R * math.cos(a), R * math.sin(a)) for nm, a in zip(names, ang)}
    trees = [FormationGraph(lead=nm, goal=(-R * math.cos(a), -R * math.sin(a)))
             for nm, a in zip(names, ang)]
    return Scenario(formation=trees, constraints=ConstraintGraph(()), initial=initial,
                    robot=SingleIntegrator(max_speed),
                    duration=_crowd_duration(duration, 2 * R, max_speed), dt=dt,
                    collisions=_collisions(min_distance, critical_distance, sidestep),
                    name=kwargs.pop("name", f"circle_swap_{n}"), **kwargs)


def crossing(*, n: int = 20, spacing: float = 1.0, distance: float = 10.0,
             min_distance: float = 0.4, critical_distance: float = 0.6, sidestep: float = 1.75,
             max_speed: float = 1.0, duration: float = 0.0, dt: float = 0.05,
             **kwargs: Any) -> Scenario:
    """Two groups crossing at right angles: ``n`` robots, half going east, half north.

    Each group is a square grid of ``spacing`` [m] whose centre starts ``distance`` [m]
    west (south) of the origin and whose goals are the same grid ``distance`` east
    (north) of it; each robot a team of one, every pair kept apart as in
    :func:`circle_swap`.

    Examples
    --------
    >>> import qpformation as qf
    >>> len(qf.scenarios.crossing(n=4).robots)
    4
    """
    _passed_on("crossing", kwargs)
    n = _count(n, "crossing: n", 2)
    half = [n // 2, n - n // 2]
    initial: dict[str, tuple[float, float]] = {}
    trees = []
    for g, (m, axis) in enumerate(zip(half, ((1.0, 0.0), (0.0, 1.0)))):
        side = math.ceil(math.sqrt(m))
        for k in range(m):
            a, b = (k % side - (side - 1) / 2) * spacing, (k // side - (side - 1) / 2) * spacing
            # along the group's axis a, across it b
            ex, ey = axis
            start = (ex * (a - distance) - ey * b, ey * (a - distance) + ex * b)
            goal = (ex * (a + distance) - ey * b, ey * (a + distance) + ex * b)
            name = f"{'EN'[g]}{k}"
            initial[name] = start
            trees.append(FormationGraph(lead=name, goal=goal))
    return Scenario(formation=trees, constraints=ConstraintGraph(()), initial=initial,
                    robot=SingleIntegrator(max_speed),
                    duration=_crowd_duration(duration, 2 * distance, max_speed), dt=dt,
                    collisions=_collisions(min_distance, critical_distance, sidestep),
                    name=kwargs.pop("name", f"crossing_{n}"), **kwargs)


def room(*, n: int = 30, seed: int = 0, size: float = 12.0, obstacles: int = 4,
         obstacle_radius: float = 0.8, band: float = 0.3, min_distance: float = 0.4,
         critical_distance: float = 0.6, sidestep: float = 1.75, max_speed: float = 1.0,
         duration: float = 0.0, dt: float = 0.05, **kwargs: Any) -> Scenario:
    """``n`` robots to random goals in a square room of side ``size`` [m] with disk obstacles.

    ``obstacles`` disks of radius ``obstacle_radius`` [m] (kept out by every robot,
    :class:`~qpformation.ObstacleConstraint`, critical ``band`` [m] from the edge), at
    least ``2·min_distance`` apart; starts and goals drawn uniformly (``seed``), each
    at least ``1.5·min_distance`` from every other start (goal) and ``band`` clear of
    every obstacle. Each robot is a team of one; its potential is the quadratic one,
    so a robot can stop behind an obstacle (counted as deadlocked).

    Examples
    --------
    >>> import qpformation as qf
    >>> len(qf.scenarios.room(n=6, seed=1).robots)
    6
    """
    _passed_on("room", kwargs)
    n = _count(n, "room: n", 2)
    rng = np.random.default_rng(_count(seed, "room: seed", 0))
    centres: list[Any] = []
    for _ in range(1000 * max(obstacles, 1)):
        if len(centres) >= obstacles:
            break
        c = rng.uniform(obstacle_radius + 1.0, size - obstacle_radius - 1.0, 2)
        if all(np.linalg.norm(c - o) > 2 * obstacle_radius + 2 * min_distance for o in centres):
            centres.append(c)

    def points() -> list[Any]:
        out: list[Any] = []
        for _ in range(10000 * n):
            if len(out) >= n:
                return out
            p = rng.uniform(0.5, size - 0.5, 2)
            if all(np.linalg.norm(p - o) > obstacle_radius + band + min_distance
                   for o in centres) and all(np.linalg.norm(p - q) > 1.5 * min_distance
                                             for q in out):
                out.append(p)
        raise InvalidInputError(f"room: no room for {n} robots in a {size:g} m room with "
                                f"{obstacles} obstacles; use a larger size")

    starts, goals = points(), points()
    names = [f"P{k}" for k in range(n)]
    initial = {nm: (float(p[0]), float(p[1])) for nm, p in zip(names, starts)}
    trees = [FormationGraph(lead=nm, goal=(float(g[0]), float(g[1])))
             for nm, g in zip(names, goals)]
    cons = [ObstacleConstraint(nm, (float(c[0]), float(c[1])), obstacle_radius,
                               obstacle_radius + band) for nm in names for c in centres]
    return Scenario(formation=trees, constraints=ConstraintGraph(tuple(cons)), initial=initial,
                    robot=SingleIntegrator(max_speed),
                    duration=_crowd_duration(duration, size * math.sqrt(2), max_speed), dt=dt,
                    collisions=_collisions(min_distance, critical_distance, sidestep),
                    name=kwargs.pop("name", f"room_{n}_{seed}"), **kwargs)


def formations_passing(*, distance: float = 8.0, lateral: float = 0.0, radius: float = 1.6,
                       critical_radius: float = 1.3, min_distance: float = 0.4,
                       critical_distance: float = 0.6, sidestep: float = 1.75,
                       max_speed: float = 1.0, duration: float = 0.0, dt: float = 0.05,
                       **kwargs: Any) -> Scenario:
    """Two five-robot formations of Fig. 1's shape heading through each other.

    Team ``A`` starts ``distance`` [m] west of the origin heading east, team ``B``
    ``distance`` east heading west (``lateral`` [m] apart north–south); each keeps
    Fig. 1's range constraints (``radius``, ``critical_radius`` [m]) and every pair of
    the ten robots is kept ``min_distance`` apart (:class:`~qpformation.Collisions`).

    Examples
    --------
    >>> import qpformation as qf
    >>> len(qf.scenarios.formations_passing().trees)
    2
    """
    _passed_on("formations_passing", kwargs)
    shape = (("R3", "R1", (-1.0, 0.0)), ("R1", "R2", (-0.8, 0.6)), ("R1", "R4", (-0.8, -0.6)),
             ("R3", "R5", (-0.8, -0.9)))
    pairs = (("R1", "R3"), ("R5", "R3"), ("R4", "R2"), ("R2", "R4"), ("R4", "R5"))
    trees, cons = [], []
    initial: dict[str, tuple[float, float]] = {}
    for team, sign in (("A", 1.0), ("B", -1.0)):
        edges = tuple((f"{team}{a[1]}", f"{team}{b[1]}", (sign * off[0], off[1]))
                      for a, b, off in shape)
        y = sign * lateral / 2
        tree = FormationGraph(lead=f"{team}3", goal=(sign * distance, y), edges=edges)
        trees.append(tree)
        sp = tree.setpoints((-sign * distance, y))
        initial.update({r: (float(p[0]), float(p[1])) for r, p in sp.items()})
        cons += [RangeConstraint(f"{team}{s[1]}", f"{team}{t[1]}", radius=radius,
                                 critical_radius=critical_radius) for s, t in pairs]
    return Scenario(formation=trees, constraints=ConstraintGraph(tuple(cons)), initial=initial,
                    robot=SingleIntegrator(max_speed),
                    duration=_crowd_duration(duration, 2 * distance, max_speed), dt=dt,
                    collisions=_collisions(min_distance, critical_distance, sidestep),
                    name=kwargs.pop("name", "formations_passing"), **kwargs)
