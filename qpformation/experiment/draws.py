"""A sweep's draws for one instance: jitter, faults, a random sphere world, the collision pairs."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import NavigationFunctionError, QPFormationError
from ..model.constraints import Constraint
from ..model.faults import Fail, Fault, Slow
from ..model.obstacles import CollisionConstraint
from ..model.scenario import Scenario
from ..model.world import NavigationFunction, SphereWorld
from .checker import Checker
from .spec import (
    SweepSpec,
    SweepWorld,
)

__all__ = []


def randomise(ck: Checker, base: Scenario, sweep: SweepSpec, rng: np.random.Generator
               ) -> dict[str, Any]:
    """The sweep's perturbation and random faults of one instance, as changes of ``base``."""
    changes: dict[str, Any] = {}
    if sweep.perturb > 0:
        q = base.initial_positions() + rng.uniform(-sweep.perturb, sweep.perturb,
                                                   size=(base.network.n, 2))
        changes["initial"] = {r: (float(q[k, 0]), float(q[k, 1]))
                              for k, r in enumerate(base.robots)}
    f = sweep.faults
    if f is not None:
        if f.robots == "all":
            pool = list(base.robots)
        elif f.robots == "followers":
            pool = [r for r, lead in zip(base.robots, base.network.is_lead) if not lead]
        else:
            pool = list(f.robots)
            for r in pool:
                if r not in base.robots:
                    raise ck.fail("sweep.faults.robots", f"unknown robot {r!r}; robots are "
                                                         f"{list(base.robots)}")
        count = int(rng.integers(f.count[0], f.count[1] + 1))
        count = min(count, len(pool))
        chosen: list[int] = (rng.choice(len(pool), size=count, replace=False).tolist()
                             if count else [])
        new: list[Fault] = []
        for idx in chosen:
            robot = pool[int(idx)]
            start = float(rng.uniform(*f.start))
            dur = f.duration[0] if f.duration[0] == f.duration[1] else float(
                rng.uniform(*f.duration))
            params = ({"factor": float(rng.uniform(*f.factor))} if issubclass(f.kind, Slow)
                      else {})
            new.append(make_fault(f.kind, robot, start, dur, params))
        changes["faults"] = tuple(base.faults) + tuple(new)
    return changes


def collision_pairs(ck: Checker, value: Any, robots: Sequence[str],
                initial: Mapping[str, tuple[float, float]]) -> list[Constraint]:
    """``[scenario.collisions]``: a collision constraint for every pair that starts close.

    Every pair of robots at most ``within`` [m] apart at the start (after the sweep's
    perturbation) gets ``CollisionConstraint(a, b, min_distance, critical_distance)``,
    ``a`` the earlier robot of the pair.
    """
    key = "scenario.collisions"
    tab = ck.table(value, key)
    ck.keys(tab, {"within", "min_distance", "critical_distance"}, key)
    within = ck.number(ck.required(tab, "within", key), f"{key}.within", positive=True)
    d = ck.number(ck.required(tab, "min_distance", key), f"{key}.min_distance", positive=True)
    dc = ck.number(ck.required(tab, "critical_distance", key), f"{key}.critical_distance",
                   positive=True)
    if dc <= d:
        raise ck.fail(f"{key}.critical_distance", f"must be larger than min_distance ({d}), "
                                                  f"got {dc}")
    if within < dc:
        raise ck.fail(f"{key}.within", f"must be at least critical_distance ({dc}), got "
                                       f"{within}: a closer pair would have no constraint")
    q = np.array([initial[r] for r in robots], dtype=float)
    dist = np.linalg.norm(q[:, None, :] - q[None, :, :], axis=-1)
    a, b = np.nonzero(np.triu(dist <= within, k=1))
    close = np.flatnonzero(dist[a, b] <= d)
    if len(close):
        i, j = int(a[close[0]]), int(b[close[0]])
        raise ck.fail(key, f"robots {robots[i]!r} and {robots[j]!r} start {dist[i, j]:.4g} m "
                           f"apart, within min_distance = {d} m (and {len(close) - 1} more "
                           "pairs); move them apart or lower min_distance")
    return [CollisionConstraint(robots[int(i)], robots[int(j)], d, dc) for i, j in zip(a, b)]


def random_world(ck: Checker, base: Scenario, initial: Mapping[str, tuple[float, float]],
                  spec: SweepWorld, rng: np.random.Generator, instance: int
                  ) -> NavigationFunction:
    """A random sphere world of ``[sweep.world]`` for one instance, its navigation function.

    The bounds are the disk centred midway between the lead's start and its goal that
    holds every start and every set-point (lead at its goal) with ``border`` to spare.
    Obstacles are placed one at a time, uniformly in the bounds, each redrawn until it
    is ``gap`` from the bounds and from the others and ``clearance`` from every start
    and set-point (at most 1,000 draws each). A world whose navigation function has a
    minimum other than the goal is drawn again, at most ``attempts`` times.
    """
    key = "sweep.world"
    robots = base.robots
    tree = base.trees[0]
    if len(base.trees) > 1:
        raise ck.fail(key, "a random world takes a scenario of one formation tree (its "
                           "navigation function is to one goal)")
    start = np.array([initial[r] for r in robots], dtype=float)
    sp = base.setpoints()
    keep = np.vstack([start, np.array([sp[r] for r in robots], dtype=float)])
    goal = np.asarray(tree.goal, dtype=float)
    center = 0.5 * (start[robots.index(tree.lead)] + goal)
    r0 = float(np.linalg.norm(keep - center, axis=1).max()) + spec.border
    last = ""
    for _ in range(spec.attempts):
        count = int(rng.integers(spec.obstacles[0], spec.obstacles[1] + 1))
        obs: list[tuple[tuple[float, float], float]] = []
        for k in range(count):
            for _draw in range(1000):
                r = float(rng.uniform(*spec.radius))
                reach = r0 - r - spec.gap
                if reach <= 0:
                    continue
                rho, ang = reach * np.sqrt(rng.random()), rng.uniform(-np.pi, np.pi)
                c = center + rho * np.array([np.cos(ang), np.sin(ang)])
                if np.linalg.norm(keep - c, axis=1).min() < r + spec.clearance:
                    continue
                if any(np.hypot(c[0] - oc[0], c[1] - oc[1]) < r + orad + spec.gap
                       for oc, orad in obs):
                    continue
                obs.append(((float(c[0]), float(c[1])), r))
                break
            else:
                raise ck.fail(key, f"instance {instance}: obstacle {k + 1} of {count} found "
                                   f"no place in 1000 draws (bounds radius {r0:.3g} m); ask "
                                   "for fewer or smaller obstacles, or a smaller gap or "
                                   "clearance")
        try:
            world = SphereWorld(bounds=((float(center[0]), float(center[1])), r0),
                                obstacles=obs, name=f"{base.name}-world")
            nav = NavigationFunction(world, tree.goal, spec.kappa)
            nav.check()
            return nav
        except NavigationFunctionError as exc:
            last = str(exc)
        except QPFormationError as exc:
            raise ck.fail(key, f"instance {instance}: {exc}") from None
    raise ck.fail(key, f"instance {instance}: no world of {spec.attempts} drawn has a "
                       f"navigation function without spurious minima at kappa = "
                       f"{spec.kappa:g} (the last: {last}); raise {key}.kappa or "
                       f"{key}.attempts")


def make_fault(cls: type[Fault], robot: str, start: float, duration: float,
                params: Mapping[str, Any]) -> Fault:
    """``cls`` acting on ``robot`` from ``start`` [s] for ``duration`` [s] (Fail: for good)."""
    if cls is Fail or issubclass(cls, Fail):
        return cls(robot, start, **params)  # type: ignore[call-arg]
    return cls(robot, start, duration, **params)  # type: ignore[call-arg]
