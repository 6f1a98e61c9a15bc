"""What a run is judged by.

:func:`summary` returns one flat dict of numbers (a row of ``runs.csv``): team-wide
figures under plain keys and per-robot / per-edge figures under ``key[NAME]``.
Time in a mode counts each sample's mode over its hold period ``[t_k, t_k + dt)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from .. import _validate as v
from ..errors import InvalidInputError, InvalidTypeError
from ..laws import motion_deviation, nearest_active
from ..model.modes import Mode
from ..model.scenario import Scenario
from ..qp.status import QPStatus
from ..sim.result import SimResult

__all__ = ["CONSTRAINT_KINDS", "DEADLOCK_MOTION", "DEADLOCK_WINDOW", "GOAL_TOLERANCE",
           "alpha_bounds", "constraint_kinds", "crowd_summary", "formation_errors",
           "mode_switches", "pair_distances", "price_of_safety", "speed_limits", "summary"]

GOAL_TOLERANCE = 0.01
"""Distance [m] under which the lead counts as arrived."""

DEADLOCK_WINDOW = 10.0
"""The final stretch of a run [s] over which a lead short of its goal must move."""

DEADLOCK_MOTION = 0.05
"""A lead short of its goal that moved less than this [m] over the final
:data:`DEADLOCK_WINDOW` is deadlocked."""

_DECIDED = int(QPStatus.DECIDED_EXACTLY)


#: The summary's count of broken samples per constraint class: column → class name.
CONSTRAINT_KINDS = {"range_violations": "RangeConstraint",
                    "obstacle_hits": "ObstacleConstraint",
                    "collisions": "CollisionConstraint"}


def constraint_kinds(result: SimResult) -> np.ndarray:
    """The class name of each constraint edge of a run (m,), from its metadata.

    ``""`` for every edge when the metadata does not list the constraints.

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> qf.metrics.constraint_kinds(result).tolist()
    ['RangeConstraint', 'RangeConstraint']
    """
    _result(result, "constraint_kinds")
    listed = result.meta.get("scenario", {}).get("constraints", [])
    m = len(result.constraint_labels)
    if len(listed) != m:
        return np.full(m, "", dtype=object)
    return np.array([c.get("type", "") for c in listed], dtype=object)


def _result(result: Any, function: str) -> SimResult:
    if not isinstance(result, SimResult):
        raise InvalidTypeError(f"{function}() takes a SimResult, got {type(result).__name__}")
    return result


def formation_errors(result: SimResult) -> np.ndarray:
    """Distance of every robot to its set-point over time (T, n) [m] (the lead: to its goal).

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> qf.metrics.formation_errors(result).shape
    (41, 3)
    """
    _result(result, "formation_errors")
    return np.asarray(np.linalg.norm(result.positions - result.setpoints(), axis=-1))


def pair_distances(result: SimResult, min_distance: float) -> tuple[np.ndarray, np.ndarray]:
    """Every sample's smallest distance between two robots, and its overlapping pairs.

    Parameters
    ----------
    result : SimResult
    min_distance : float
        ``d`` [m]: a pair closer than this overlaps.

    Returns
    -------
    smallest : ndarray (T,)
        The smallest distance between two robots at each sample [m] (inf with one robot).
    overlaps : ndarray of int (T,)
        How many pairs are closer than ``d`` at each sample (k-d tree per sample).

    Examples
    --------
    >>> import qpformation as qf
    >>> run = qf.simulate(qf.scenarios.circle_swap(n=4, duration=1.0),
    ...                   qf.QPSafetyFilter(safety="sampled"))
    >>> smallest, overlaps = qf.metrics.pair_distances(run, 0.4)
    >>> bool(smallest.min() >= 0.4), int(overlaps.sum())
    (True, 0)
    """
    _result(result, "pair_distances")
    d = v.real(min_distance, "pair_distances: min_distance", positive=True)
    T, n = result.positions.shape[:2]
    smallest = np.full(T, np.inf)
    overlaps = np.zeros(T, dtype=np.int64)
    if n < 2:
        return smallest, overlaps
    below = float(np.nextafter(d, 0.0))
    for k in range(T):
        tree = cKDTree(result.positions[k])
        smallest[k] = float(tree.query(result.positions[k], k=2)[0][:, 1].min())
        if smallest[k] < d:
            overlaps[k] = len(tree.query_pairs(below, output_type="ndarray"))
    return smallest, overlaps


def crowd_summary(result: SimResult, goal_tolerance: float = GOAL_TOLERANCE
                  ) -> dict[str, Any]:
    """The figures of several teams and of a team's ``Collisions``: overall and per team.

    Returns
    -------
    dict
        ``teams`` (the formation trees), ``teams_at_goal`` (leads within
        ``goal_tolerance`` [m] of their goal at the end), ``time_all_at_goal`` [s]
        (first sample with every lead within it; NaN if never), ``deadlocked`` (leads
        short of their goal at the end that moved less than :data:`DEADLOCK_MOTION`
        over the final :data:`DEADLOCK_WINDOW`), and with the scenario's
        ``Collisions``, ``min_pair_distance`` [m] (smallest distance between any two
        robots over the run) and ``overlaps`` (pair-samples closer than
        ``min_distance``). Per team with followers ``lead_time_to_goal[LEAD]`` [s] and
        ``final_formation_error[LEAD]`` [m] (largest over its followers).

    Examples
    --------
    >>> import qpformation as qf
    >>> run = qf.simulate(qf.scenarios.circle_swap(n=4, duration=1.0),
    ...                   qf.QPSafetyFilter(safety="sampled"))
    >>> row = qf.metrics.crowd_summary(run)
    >>> row["overlaps"], row["teams"]
    (0, 4)
    """
    _result(result, "crowd_summary")
    out: dict[str, Any] = {}
    is_lead = result.is_lead
    leads = np.flatnonzero(is_lead)
    err = formation_errors(result)
    near = err[:, leads] < goal_tolerance
    out["teams"] = int(len(leads))
    out["teams_at_goal"] = int(near[-1].sum())
    every = np.flatnonzero(near.all(axis=1))
    out["time_all_at_goal"] = float(result.t[every[0]]) if len(every) else float("nan")
    back = int(np.searchsorted(result.t, result.t[-1] - DEADLOCK_WINDOW - 1e-9))
    moved = np.linalg.norm(result.positions[-1, leads] - result.positions[back, leads], axis=1)
    out["deadlocked"] = int(np.count_nonzero(~near[-1] & (moved < DEADLOCK_MOTION)))
    col = result.meta.get("scenario", {}).get("collisions")
    if col:
        smallest, overlaps = pair_distances(result, float(col["min_distance"]))
        out["min_pair_distance"] = float(smallest.min())
        out["overlaps"] = int(overlaps.sum())
    root = np.asarray(result.leader, dtype=np.intp)
    for _ in range(max(len(root), 1).bit_length() + 1):
        root = root[root]
    for k in leads:
        team = np.flatnonzero((root == k) & ~is_lead)
        if not len(team):
            continue
        name = result.robots[int(k)]
        arrived = np.flatnonzero(err[:, k] < goal_tolerance)
        out[f"lead_time_to_goal[{name}]"] = (float(result.t[arrived[0]]) if len(arrived)
                                             else float("nan"))
        out[f"final_formation_error[{name}]"] = float(err[-1, team].max())
    return out


def alpha_bounds(result: SimResult, scenario: Scenario) -> np.ndarray:
    """The eq. 6 bound on α along a run (T, n) [dimensionless].

    For a CRITICAL robot, with ``g*`` its active constraint of largest ``g``,
    ``‖∇φ‖² / |∇φ·∇g*|`` when ``∇φ·∇g* < 0`` and ``inf`` otherwise (eq. 6); NaN for
    robots that are not CRITICAL. ``∇φ`` and ``∇g*`` are evaluated on the run's true
    positions, with the constraints of ``scenario`` (the scenario of the run).

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> qf.metrics.alpha_bounds(result, scenario).shape
    (41, 3)
    """
    _result(result, "alpha_bounds")
    if not isinstance(scenario, Scenario):
        raise InvalidTypeError(f"alpha_bounds() takes the run's Scenario, "
                               f"got {type(scenario).__name__}")
    net = scenario.network
    if net.robots != result.robots:
        raise InvalidInputError(f"alpha_bounds: the scenario's robots {list(net.robots)} are "
                                f"not the result's {list(result.robots)}")
    grad_phi = result.potential_gradients()
    out = np.full(result.modes.shape, np.nan)
    for k, q in enumerate(result.positions):
        critical = result.modes[k] == Mode.CRITICAL
        if not critical.any():
            continue
        g, _, grad_g = net.evaluate(q.take(net.source, axis=0), q.take(net.target, axis=0))
        best = nearest_active(g, g >= net.delta, net.target, net.n)
        gstar = np.where((best >= 0)[:, None], grad_g.take(np.maximum(best, 0), axis=0), 0.0)
        dot = np.einsum("ij,ij->i", grad_phi[k], gstar)
        pp = np.einsum("ij,ij->i", grad_phi[k], grad_phi[k])
        bound = np.where(dot < 0, pp / np.where(dot < 0, -dot, 1.0), np.inf)       # eq. 6
        out[k, critical] = bound[critical]
    return out


def price_of_safety(result: SimResult) -> np.ndarray:
    """``Σᵢ‖sat(u_i) − sat(u_nom,i)‖²`` at every sample (T,) [m²/s²].

    ``u_i`` is the recorded command, ``u_nom,i = −k∇φ_i`` eq. 3 on the true positions
    (``∇φ`` the laws' own, the navigation function's for a lead in a world:
    :meth:`~qpformation.SimResult.potential_gradients`; ``k``: the controller's
    ``gain``, 1 if it records none) and ``sat`` the saturation
    by norm to each robot's speed limit: how far the commanded motion is from the
    motion eq. 3 would command, whatever the controller (the closed-form law included).
    NaN if the run's metadata has no speed limit.

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> qf.metrics.price_of_safety(result).shape
    (41,)
    """
    _result(result, "price_of_safety")
    gain = float(result.meta.get("controller", {}).get("params", {}).get("gain", 1.0))
    vmax = speed_limits(result)
    if vmax is None:
        return np.full(len(result.t), np.nan)
    T, n = result.modes.shape
    with np.errstate(over="ignore", invalid="ignore"):    # a loaded file's wild values
        u_nom = -gain * result.potential_gradients()                  # eq. 3
        dev = motion_deviation(result.commands.reshape(T * n, 2), u_nom.reshape(T * n, 2),
                               vmax if np.ndim(vmax) == 0 else np.tile(vmax, T))
    return np.asarray(dev.reshape(T, n).sum(axis=1))


def speed_limits(result: SimResult) -> float | np.ndarray | None:
    """The robots' speed limit [m/s] from the run's metadata.

    One number, or one per robot (n,) for a mixed team; None where the metadata has
    none.

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> qf.metrics.speed_limits(result)
    0.2
    """
    robot = result.meta.get("scenario", {}).get("robot", {})
    if not isinstance(robot, dict):
        return None
    if robot.get("type") == "MixedTeam":
        each = robot.get("robots", {})
        speeds = [each.get(r, {}).get("max_speed") for r in result.robots]
        if any(not isinstance(x, (int, float)) for x in speeds):
            return None
        return np.asarray(speeds, dtype=float)
    vmax = robot.get("max_speed")
    return float(vmax) if isinstance(vmax, (int, float)) else None


def mode_switches(result: SimResult) -> np.ndarray:
    """Number of mode changes of each robot (n,).

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> qf.metrics.mode_switches(result).tolist()
    [0, 0, 0]
    """
    _result(result, "mode_switches")
    return np.asarray(np.count_nonzero(np.diff(result.modes, axis=0), axis=0))


def summary(result: SimResult, goal_tolerance: float = GOAL_TOLERANCE) -> dict[str, Any]:
    """The run's figures.

    Parameters
    ----------
    result : SimResult
    goal_tolerance : float
        Distance [m] under which the lead counts as arrived (1 cm).

    Returns
    -------
    dict
        ``max_g`` (largest g over all edges), ``max_distance`` [m] (largest
        constraint-edge distance), ``unsafe_steps`` (samples × edges with g ≥ 0),
        ``broken_steps`` (samples × edges with g > 0: the constraint broken), and
        the same count for each kind of constraint: ``range_violations`` (range
        constraints), ``obstacle_hits`` (obstacle constraints) and ``collisions``
        (collision constraints) (:data:`CONSTRAINT_KINDS`; 0 without that kind),
        ``min_obstacle_clearance`` [m] (smallest distance of a robot to the edge of an
        obstacle it keeps out of; NaN without obstacle constraints),
        ``min_pair_distance`` [m] (smallest distance between the two robots of a
        collision constraint; NaN without),
        ``max_distance_ratio`` (largest range-edge distance over its radius
        [dimensionless]; NaN without range constraints),
        ``violation_time`` [s] (edge-seconds with g ≥ 0: time a constraint was
        violated, summed over the edges; not ``time_unsafe``, the robot-seconds in
        the UNSAFE mode), ``entered_unsafe`` (1 if any
        robot was ever UNSAFE), ``time_safe/critical/unsafe`` [robot-s],
        ``mode_switches``, ``chattering_rate`` [1/s] (switches per second while any
        robot is CRITICAL or UNSAFE), ``lead_goal_distance`` [m] (final),
        ``lead_time_to_goal`` [s] (first time within ``goal_tolerance``, NaN if
        never), ``lead_at_goal`` (1 if the lead came within ``goal_tolerance`` of its
        goal, else 0), ``final_formation_error`` [m] (largest over followers),
        ``path_length`` [m] (team total), ``control_effort`` [m²/s] (∫Σ‖v‖² dt of
        the applied velocities), ``control_time_median`` / ``control_time_max`` [s]
        (controller wall time per team step), ``out_of_sight_time`` [s]
        (edge-seconds with the two robots of a constraint edge farther apart than
        the scenario's ``Sensing.sensing_range``; 0 without a range),
        ``held_views`` (samples × views at which a robot held an old view of a
        neighbour, ``SimResult.info["seen_*"]``; 0 when the sensor does not say);
        ``exact_decisions`` (samples × robots whose QP the backend left without a
        verdict and the exact 2-variable solution decided, status
        ``QPStatus.DECIDED_EXACTLY``: OSQP after a stall; 0 without a QP);
        ``price_of_safety`` [m²/s²] (mean over the steps of :func:`price_of_safety`) and
        ``price_of_safety_max``; and per edge ``max_g[E]``,
        ``max_distance[E]``, ``violation_time[E]``, per robot ``time_safe[R]``,
        ``time_critical[R]``, ``time_unsafe[R]``, ``mode_switches[R]``,
        ``formation_error[R]`` (final), ``path_length[R]``.

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> sorted(qf.metrics.summary(result))[:4]
    ['broken_steps', 'chattering_rate', 'collisions', 'control_effort']
    """
    _result(result, "summary")
    v.real(goal_tolerance, "summary: goal_tolerance", positive=True)
    dt = result.dt
    robots = result.robots
    labels = result.constraint_labels
    g = result.constraint_values
    dist = result.edge_distances()
    held = slice(0, max(len(result.t) - 1, 1))
    modes = result.modes[held]
    out: dict[str, Any] = {}
    out["max_g"] = float(g.max()) if g.size else float("nan")
    out["max_distance"] = float(dist.max()) if dist.size else float("nan")
    out["unsafe_steps"] = int(np.count_nonzero(g >= 0))
    out["broken_steps"] = int(np.count_nonzero(g > 0))
    kinds = constraint_kinds(result)
    for key, kind in CONSTRAINT_KINDS.items():
        out[key] = int(np.count_nonzero(g[:, kinds == kind] > 0))
    listed = result.meta.get("scenario", {}).get("constraints", [])
    obstacle = kinds == "ObstacleConstraint"
    edge = np.array([c.get("radius", np.nan) if o else np.nan for c, o in zip(listed, obstacle)],
                    dtype=float)
    if obstacle.any() and len(g):                    # g = r² − ‖q − c‖²: ‖q − c‖ = √(r² − g)
        r = edge[obstacle]
        far = np.sqrt(np.maximum(r * r - g[:, obstacle], 0.0))
        out["min_obstacle_clearance"] = float((far - r).min())
    else:
        out["min_obstacle_clearance"] = float("nan")
    pair = kinds == "CollisionConstraint"
    out["min_pair_distance"] = (float(dist[:, pair].min()) if pair.any() and len(dist)
                                else float("nan"))
    radius = np.array([c.get("radius", np.nan) if c.get("type") == "RangeConstraint" else np.nan
                       for c in result.meta.get("scenario", {}).get("constraints", [])],
                      dtype=float)
    ranged = np.isfinite(radius) if len(radius) == dist.shape[1] else np.zeros(0, dtype=bool)
    out["max_distance_ratio"] = (float((dist[:, ranged] / radius[ranged]).max())
                                 if ranged.any() and len(dist) else float("nan"))
    out["violation_time"] = float(np.count_nonzero(g[held] >= 0) * dt)
    out["entered_unsafe"] = int(bool((result.modes == Mode.UNSAFE).any()))
    for m in Mode:
        out[f"time_{m.name.lower()}"] = float(np.count_nonzero(modes == m) * dt)
    sw = mode_switches(result)
    out["mode_switches"] = int(sw.sum())
    busy = (result.modes != Mode.SAFE).any(axis=1)
    busy_time = float(np.count_nonzero(busy[held]) * dt)
    switches_busy = int(np.count_nonzero(np.diff(result.modes, axis=0)[busy[1:] | busy[:-1]]))
    out["chattering_rate"] = switches_busy / busy_time if busy_time > 0 else 0.0
    err = formation_errors(result)
    lead = result.lead
    out["lead_goal_distance"] = float(err[-1, lead])
    arrived = np.flatnonzero(err[:, lead] < goal_tolerance)
    out["lead_time_to_goal"] = float(result.t[arrived[0]]) if len(arrived) else float("nan")
    out["lead_at_goal"] = int(len(arrived) > 0)
    followers = np.flatnonzero(~result.is_lead)
    out["final_formation_error"] = float(err[-1, followers].max()) if len(followers) else 0.0
    steps = np.linalg.norm(np.diff(result.positions, axis=0), axis=-1)
    path = steps.sum(axis=0)
    out["path_length"] = float(path.sum())
    vel = result.velocities[held]
    out["control_effort"] = float(np.einsum("tij,tij->", vel, vel) * dt)
    out["control_time_median"] = float(np.median(result.control_time))
    out["control_time_max"] = float(np.max(result.control_time))
    sensing = result.meta.get("scenario", {}).get("sensing") or {}
    reach = sensing.get("sensing_range") if isinstance(sensing, dict) else None
    out["out_of_sight_time"] = (float(np.count_nonzero(dist[held] > reach) * dt)
                                if reach is not None else 0.0)
    out["held_views"] = int(sum(np.count_nonzero(~np.asarray(result.info[key], dtype=bool))
                                for key in ("seen_leader", "seen_source", "seen_target")
                                if key in result.info))
    status = result.info.get("status")
    out["exact_decisions"] = (int(np.count_nonzero(np.asarray(status) == _DECIDED))
                              if status is not None else 0)
    price = price_of_safety(result)[held]
    out["price_of_safety"] = float(price.mean()) if len(price) else float("nan")
    out["price_of_safety_max"] = float(price.max()) if len(price) else float("nan")
    if "leads" in result.meta or result.meta.get("scenario", {}).get("collisions"):
        crowd = crowd_summary(result, goal_tolerance)
        if "min_pair_distance" in crowd and np.isfinite(out["min_pair_distance"]):
            crowd["min_pair_distance"] = min(crowd["min_pair_distance"],
                                             out["min_pair_distance"])
        out.update(crowd)
    for e, lab in enumerate(labels):
        out[f"max_g[{lab}]"] = float(g[:, e].max())
        out[f"max_distance[{lab}]"] = float(dist[:, e].max())
        out[f"violation_time[{lab}]"] = float(np.count_nonzero(g[held, e] >= 0) * dt)
    for k, r in enumerate(robots):
        for m in Mode:
            out[f"time_{m.name.lower()}[{r}]"] = float(np.count_nonzero(modes[:, k] == m) * dt)
        out[f"mode_switches[{r}]"] = int(sw[k])
        if not result.is_lead[k]:
            out[f"formation_error[{r}]"] = float(err[-1, k])
        out[f"path_length[{r}]"] = float(path[k])
    return out
