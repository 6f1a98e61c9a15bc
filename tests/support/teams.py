"""Random teams whose constraints all hold: the one-step theorem's cases, for every model."""

from __future__ import annotations

import numpy as np

import qpformation as qf


def weighted_range(source, target, a, b, r):
    """A convex ellipse range ``g = a d_x² + b d_y² − r²`` (``∇²g = 2 diag(a, b)``)."""
    W = np.array([a, b])

    def g(qs, qt):
        d = qt - qs
        return float(np.sum(W * d * d) - r * r)

    return qf.ConvexConstraint(source, target, g=g,
                               grad_source=lambda qs, qt: -2.0 * W * (qt - qs),
                               grad_target=lambda qs, qt: 2.0 * W * (qt - qs),
                               threshold=-0.3 * r * r, curvature=2.0 * max(a, b))


def random_team(rng, n, ellipses=False):
    """A random team whose constraints all hold (g ≤ 0), many of them near the boundary.

    Positions are a random walk of steps near the range; every pair closer than the
    range may carry a constraint (several per robot); the formation is a random tree
    whose set-points are the positions plus noise (condition (1) may then fail: the
    caller drops such draws).
    """
    r = float(rng.uniform(1.0, 2.0))
    names = [f"R{k}" for k in range(n)]
    q = np.zeros((n, 2))
    parents = [int(rng.integers(0, k)) for k in range(1, n)]
    for k, p in enumerate(parents, start=1):
        ang = rng.uniform(-np.pi, np.pi)
        q[k] = q[p] + r * rng.uniform(0.7, 1.0) * np.array([np.cos(ang), np.sin(ang)])
    cons = []
    for i in range(n):
        for j in range(n):
            d = np.linalg.norm(q[i] - q[j])
            if i != j and d < r and (j == parents[i - 1] if i else False or rng.random() < 0.3):
                if ellipses and rng.random() < 0.3:
                    a, b = rng.uniform(0.5, 1.0, size=2)
                    if a * (q[i] - q[j])[0] ** 2 + b * (q[i] - q[j])[1] ** 2 < r * r:
                        cons.append(weighted_range(names[j], names[i], a, b, r))
                    continue
                cons.append(qf.RangeConstraint(names[j], names[i], radius=r,
                                               critical_radius=r * rng.uniform(0.6, 0.95)))
    offsets = [(names[p], names[k], tuple(q[k] - q[p] + rng.normal(0, 0.2, 2)))
               for k, p in enumerate(parents, start=1)]
    goal = tuple(q[0] + rng.normal(0, 5.0, 2))
    return names, q, cons, offsets, goal, r


#: The robot kinds a drawn team may mix.
KINDS = ("point", "unicycle", "car")


def random_model(rng: np.random.Generator, kind: str, vmax: float, dt: float):
    """A robot model of ``kind`` with random parameters and speed limit ``vmax`` [m/s].

    Unicycles draw a reference distance of 5–50 cm, a turn-rate limit that binds or
    none, and a loop of one sub-step up to many per period; cars a wheelbase, a
    steering limit from 0.2 to 1.3 rad and a loop short enough for a forward cone
    (``v·h ≤ 2l``).
    """
    if kind == "point":
        return qf.SingleIntegrator(vmax)
    ell = float(rng.uniform(0.05, 0.5))
    sub = float(rng.choice([dt, dt / 3, 0.01, 0.002]))
    if kind == "unicycle":
        turn = float(rng.choice([np.inf, rng.uniform(0.2, 3.0)]))
        return qf.Unicycle(reference_distance=ell, max_speed=vmax, max_turn_rate=turn,
                           substep=sub)
    sub = min(sub, 1.9 * ell / vmax)
    return qf.CarLike(wheelbase=float(rng.uniform(0.1, 0.6)), reference_distance=ell,
                      max_speed=vmax, max_steering_angle=float(rng.uniform(0.2, 1.3)),
                      substep=sub)
