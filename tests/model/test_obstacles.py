"""Obstacle and collision constraints: concave ``g``, kept by the sampled filter.

The claim (``docs/design.md``, *Worlds with obstacles*): for concave ``g`` the tangent
plane bounds ``g``
from above, so the sampled filter's linear row with ``L = 0`` keeps ``g ≤ 0`` one step
ahead whatever subset of robots is stopped or slowed; simulated runs among obstacles
keep every constraint at every sample.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from support.worlds import corridor

import qpformation as qf
from qpformation.controllers import Views, control_step, perfect_views
from qpformation.laws import team_terms
from qpformation.qp.options import FilterOptions
from qpformation.qp.rows import assemble, row_plan
from qpformation.qp.status import RowKind


def _fd_check(c: qf.Constraint, rng: np.random.Generator) -> None:
    qs, qt = rng.normal(0, 2, (50, 2)), rng.normal(0, 2, (50, 2))
    g, gs, gt = c.evaluate(qs, qt)
    h = 1e-6
    for e in np.eye(2):
        np.testing.assert_allclose((c.evaluate(qs, qt + h * e)[0] - c.evaluate(qs, qt - h * e)[0])
                                   / (2 * h), gt @ e, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose((c.evaluate(qs + h * e, qt)[0] - c.evaluate(qs - h * e, qt)[0])
                                   / (2 * h), gs @ e, rtol=1e-6, atol=1e-6)


def test_gradients_match_finite_differences() -> None:
    rng = np.random.default_rng(7)
    _fd_check(qf.ObstacleConstraint("R1", (0.5, -0.2), 0.7, 1.0), rng)
    _fd_check(qf.CollisionConstraint("R1", "R2", 0.3, 0.5), rng)
    g, gs, gt = qf.ObstacleConstraint("R1", (0.5, -0.2), 0.7, 1.0).evaluate(
        np.zeros((1, 2)), np.array([[0.5, 0.8]]))
    np.testing.assert_allclose(g, [0.49 - 1.0])
    np.testing.assert_allclose(gs, 0.0)


@settings(max_examples=200)
@given(st.integers(0, 2**32 - 1))
def test_the_tangent_plane_bounds_concave_g_from_above(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cons = [qf.ObstacleConstraint("R1", tuple(rng.normal(0, 1, 2)), 0.5, 0.8),
            qf.CollisionConstraint("R1", "R2", 0.4, 0.6)]
    qs, qt = rng.normal(0, 1, (1, 2)), rng.normal(0, 1, (1, 2))
    hs, ht = rng.normal(0, 1, (1, 2)), rng.normal(0, 1, (1, 2))
    for c in cons:
        assert c.curvature_bound == 0.0
        g, gs, gt = c.evaluate(qs, qt)
        g1 = c.evaluate(qs + hs, qt + ht)[0]
        assert g1[0] <= g[0] + float(gs[0] @ hs[0] + gt[0] @ ht[0]) + 1e-12


def test_regions_labels_and_bad_input() -> None:
    o = qf.ObstacleConstraint("R2", (1.0, 2.0), 0.5, 0.7)
    assert (o.source, o.target, o.robot) == ("R2", "R2", "R2")
    assert o.label == "R2|obstacle(1, 2)"
    assert o.delta == pytest.approx(0.25 - 0.49)
    c = qf.CollisionConstraint("R1", "R2", 0.3, 0.5)
    assert c.delta == pytest.approx(0.09 - 0.25)
    with pytest.raises(qf.InvalidInputError, match="robot 'R2': critical_radius .* larger"):
        qf.ObstacleConstraint("R2", (1.0, 2.0), 0.5, 0.5)
    with pytest.raises(qf.InvalidInputError, match="robot 'R2': radius must be > 0"):
        qf.ObstacleConstraint("R2", (1.0, 2.0), -0.5, 0.5)
    with pytest.raises(qf.InvalidInputError, match="R1->R2: critical_distance .* larger"):
        qf.CollisionConstraint("R1", "R2", 0.5, 0.4)
    with pytest.raises(qf.InvalidInputError, match="cannot constrain itself"):
        qf.CollisionConstraint("R1", "R1", 0.3, 0.5)


def _pair(cons: list[qf.Constraint], initial: dict, goal=(0.0, 6.0)) -> qf.Scenario:
    formation = qf.FormationGraph(lead="R1", goal=goal, edges=[("R1", "R2", (0.0, -1.0))])
    return qf.Scenario(formation=formation, constraints=cons, initial=initial)


def test_start_and_condition_one_extend_to_the_new_constraints() -> None:
    with pytest.raises(qf.InvalidInputError, match="robot 'R2' starts inside constraint "
                                                   r"R2\|obstacle\(0, -1\)"):
        _pair([qf.ObstacleConstraint("R2", (0.0, -1.0), 0.3, 0.5)],
              {"R1": (0.0, 0.0), "R2": (0.0, -1.1)})
    with pytest.raises(qf.InvalidInputError, match="'R2' starts inside constraint R1->R2"):
        _pair([qf.CollisionConstraint("R1", "R2", 0.3, 0.5)],
              {"R1": (0.0, 0.0), "R2": (0.0, -0.2)})
    with pytest.raises(qf.errors.ConditionOneError, match=r"R2\|obstacle\(0, 5\)"):
        _pair([qf.ObstacleConstraint("R2", (0.0, 5.0), 0.3, 0.5)],
              {"R1": (0.0, 0.0), "R2": (0.0, -1.0)})
    with pytest.raises(qf.errors.ConditionOneError, match="R1->R2"):
        _pair([qf.CollisionConstraint("R1", "R2", 1.2, 1.5)],
              {"R1": (0.0, 0.0), "R2": (2.0, -1.0)})


def test_a_one_robot_constraint_gives_one_row() -> None:
    sc = _pair([qf.ObstacleConstraint("R2", (0.51, -1.0), 0.5, 0.8)],
               {"R1": (0.0, 0.0), "R2": (0.0, -1.0)})
    net = sc.network
    views = perfect_views(net, sc.initial_positions())
    batch = assemble(net, team_terms(net, views, 1.0), FilterOptions(safety="sampled"),
                     views, sc.dt)
    assert list(batch.rows_of) == [1]
    assert int((batch.kinds == int(RowKind.CONSTRAINT)).sum()) == 1
    live = row_plan(net, FilterOptions(safety="sampled"), sc.dt).live
    assert live is not None and live.tolist() == [True, False]     # no source-side row


@st.composite
def _obstacle_case(draw):
    """A random team near obstacles and near each other, every g ≤ 0 (some near 0)."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 8))
    d = float(rng.uniform(0.2, 0.6))
    q = np.zeros((n, 2))
    for k in range(1, n):
        ang = rng.uniform(-np.pi, np.pi)
        q[k] = q[int(rng.integers(0, k))] + d * rng.uniform(1.0, 1.5) * np.array(
            [np.cos(ang), np.sin(ang)])
    names = [f"R{k}" for k in range(n)]
    cons: list[qf.Constraint] = []
    for i in range(n):
        for j in range(i + 1, n):
            if np.linalg.norm(q[i] - q[j]) < 1.5:
                cons.append(qf.CollisionConstraint(names[i], names[j], d, d * 1.5))
    for _ in range(int(rng.integers(1, 4))):
        k = int(rng.integers(0, n))
        r = float(rng.uniform(0.2, 1.0))
        ang = rng.uniform(-np.pi, np.pi)
        c = q[k] + (r + rng.uniform(0.0, 0.3)) * np.array([np.cos(ang), np.sin(ang)])
        for i in range(n):
            if np.linalg.norm(q[i] - c) < r + 2.0:
                cons.append(qf.ObstacleConstraint(names[i], tuple(c), r, r + 0.3))
    ang = rng.uniform(-np.pi, np.pi)
    goal = tuple(q[0] + 40.0 * np.array([np.cos(ang), np.sin(ang)]))
    edges = [(names[k - 1], names[k], tuple(q[k] - q[k - 1] + rng.normal(0, 0.3, 2)))
             for k in range(1, n)]
    vmax = float(rng.uniform(0.05, 2.0))
    dt = float(rng.choice([0.01, 0.05, 0.2, 0.5]))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", qf.QPFormationWarning)
            sc = qf.Scenario(formation=qf.FormationGraph(lead="R0", goal=goal, edges=edges),
                             constraints=cons, initial={m: tuple(p) for m, p in zip(names, q)},
                             robot=qf.SingleIntegrator(vmax), duration=10.0, dt=dt)
    except qf.InvalidInputError:                     # condition (1), or a start inside
        assume(False)
    factor = rng.choice([0.0, 1.0, -1.0], size=n)
    factor = np.where(factor < 0, rng.uniform(0, 1, size=n), factor)
    return sc, factor, float(rng.uniform(0.2, 5.0)), float(rng.choice([1.0, 0.5, 0.1]))


def _next_g(sc, u, factor, q):
    return sc.network.constraint_values(sc.robot.step(q.copy(), u, sc.dt, factor).state[:, :2])


@settings(max_examples=300, suppress_health_check=[HealthCheck.filter_too_much])
@given(_obstacle_case())
def test_one_step_keeps_concave_constraints_whatever_is_stopped_or_slowed(case):
    sc, factor, gain, gamma = case
    q = sc.initial_positions()
    g0 = sc.network.constraint_values(q)
    assume((g0 <= 0).all())
    out = control_step(sc, qf.QPSafetyFilter(gain=gain, safety="sampled", gamma=gamma), q)
    g1 = _next_g(sc, out.u, factor, q)
    assert (g1 <= 0).all(), f"g(k+1) = {g1.max()} from g(k) = {g0[np.argmax(g1)]}"
    g_free = _next_g(sc, out.u, np.ones(len(q)), q)
    assert (g_free <= np.minimum(0.0, (1 - gamma) * g0) + 1e-9).all()


def _noisy_views(sc: qf.Scenario, q: np.ndarray, eps: float, rng: np.random.Generator
                 ) -> Views:
    """Every view of a neighbour off by at most ``eps`` [m] (own positions exact)."""
    net = sc.network

    def seen(rows: np.ndarray) -> np.ndarray:
        e = rng.normal(size=(len(rows), 2))
        e *= (eps * rng.uniform(0.5, 1.0, size=len(rows)) / np.linalg.norm(e, axis=1))[:, None]
        return q[rows] + e

    return Views(0.0, q, seen(net.leader), seen(net.source), None, None, seen(net.target))


@settings(max_examples=200, suppress_health_check=[HealthCheck.filter_too_much])
@given(_obstacle_case(), st.floats(0.001, 0.08), st.integers(0, 2**32 - 1))
def test_the_margin_covers_view_errors_of_concave_constraints(case, eps, seed):
    """With margin ε and every view within ε, g ≤ 0 one step later on the truth."""
    sc, factor, gain, gamma = case
    q = sc.initial_positions()
    assume((sc.network.constraint_values(q) <= 0).all())
    views = _noisy_views(sc, q, eps, np.random.default_rng(seed))
    ctrl = qf.QPSafetyFilter(gain=gain, safety="sampled", gamma=gamma, margin=eps)
    ctrl.reset(sc.network, sc.dt)
    out = ctrl.compute(sc.network, views)
    g1 = _next_g(sc, out.u, factor, q)
    assert (g1 <= 0).all(), f"g(k+1) = {g1.max()}"


def _pressed_pair(ang: float) -> qf.Scenario:
    """Two robots 1 mm outside their collision distance, each heading for the other."""
    d = 0.4
    e = np.array([np.cos(ang), np.sin(ang)])
    q1 = (d + 0.001) * e
    f = qf.FormationGraph(lead="R1", goal=(5.0 * e[0], 5.0 * e[1]),
                          edges=[("R1", "R2", tuple(-1.5 * e))])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.QPFormationWarning)
        return qf.Scenario(formation=f, constraints=[qf.CollisionConstraint("R1", "R2", d, 0.6)],
                           initial={"R1": (0.0, 0.0), "R2": tuple(q1)}, duration=1.0,
                           robot=qf.SingleIntegrator(0.5), dt=0.1)


def test_without_the_margin_view_errors_break_a_collision_and_with_it_none() -> None:
    rng = np.random.default_rng(5)
    broken = {0.0: 0, 0.03: 0}
    for k in range(200):
        sc = _pressed_pair(rng.uniform(-np.pi, np.pi))
        q = sc.initial_positions()
        views = _noisy_views(sc, q, 0.03, np.random.default_rng(k))
        for eps in broken:
            ctrl = qf.QPSafetyFilter(safety="sampled", margin=eps)
            ctrl.reset(sc.network, sc.dt)
            u = ctrl.compute(sc.network, views).u
            broken[eps] += int((_next_g(sc, u, np.ones(2), q) > 0).any())
    assert broken[0.0] > 20 and broken[0.03] == 0


@pytest.mark.parametrize("backend", ["exact", "osqp"])
def test_the_sampled_filter_keeps_every_constraint_through_the_gap(backend: str) -> None:
    res = qf.simulate(corridor(), qf.QPSafetyFilter(gain=1.0, backend=backend,
                                                    safety="sampled"))
    g = res.constraint_values
    assert g.max() <= 0.0
    obstacle = [k for k, c in enumerate(corridor().constraints)
                if isinstance(c, qf.ObstacleConstraint)]
    assert g[:, obstacle].max() > -0.05                   # it did press against an obstacle
    np.testing.assert_allclose(res.positions[-1], [[0.0, 7.0], [-0.8, 6.2], [0.8, 6.2]],
                               atol=0.05)                  # and recovered its shape


def test_faulted_runs_among_random_obstacles_keep_every_constraint() -> None:
    rng = np.random.default_rng(11)
    runs = 0
    for _ in range(12):
        c = rng.uniform(-1.5, 1.5, 2) + (0.0, 3.0)
        cons: list[qf.Constraint] = [qf.RangeConstraint("R2", "R1", radius=1.6,
                                                        critical_radius=1.3),
                                     qf.CollisionConstraint("R1", "R2", 0.4, 0.6)]
        cons += [qf.ObstacleConstraint(r, tuple(c), 0.6, 0.9) for r in ("R1", "R2")]
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", qf.QPFormationWarning)
                sc = qf.Scenario(
                    formation=qf.FormationGraph(lead="R1", goal=(0.0, 6.0),
                                                edges=[("R1", "R2", (0.5, -0.8))]),
                    constraints=cons, initial={"R1": (0.0, 0.0), "R2": (0.5, -0.8)},
                    faults=[qf.Stop("R2", start=8.0, duration=4.0)], duration=50.0)
        except qf.InvalidInputError:
            continue
        res = qf.simulate(sc, qf.QPSafetyFilter(gain=1.0, safety="sampled"))
        assert res.constraint_values.max() <= 0.0
        runs += 1
    assert runs >= 8
