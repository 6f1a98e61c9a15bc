"""The sampled guarantee for a team's ``Collisions``: no two robots ever touch.

The pairs are found each step by a neighbour search within the search radius
(``docs/design.md``, *Collisions between every pair*); the one-step theorem must hold
for every pair of robots, those that got rows and those the search left out, under
faults, for point robots, unicycles, cars and mixed teams, with formation range
constraints kept at the same time.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from support.teams import KINDS, random_model, random_team

import qpformation as qf
from qpformation.controllers import control_step
from qpformation.model.collisions import Collisions, close_pairs
from qpformation.qp.rows import row_plan

pytestmark = pytest.mark.filterwarnings("ignore::qpformation.errors.SampledFixedPointWarning")


def _smallest_pair(q):
    """The smallest distance between two rows of ``q``, by brute force [m]."""
    diff = q[:, None, :] - q[None, :, :]
    dist = np.sqrt((diff ** 2).sum(axis=2))
    dist[np.diag_indices(len(q))] = np.inf
    return float(dist.min())


def _crowd(rng, n, d, box):
    """``n`` points in a square of side ``box``, every pair farther than ``d`` apart,
    many of them just outside ``d`` (each new point is put near an earlier one)."""
    q = [rng.uniform(0, box, 2)]
    while len(q) < n:
        if rng.random() < 0.6:
            base = q[int(rng.integers(len(q)))]
            ang = rng.uniform(-np.pi, np.pi)
            p = base + d * (1.0 + rng.choice([1e-9, 1e-4, 0.01, 0.3])) * np.array(
                [np.cos(ang), np.sin(ang)])
        else:
            p = rng.uniform(0, box, 2)
        if all(np.linalg.norm(p - x) > d for x in q):
            q.append(p)
    return np.array(q)


@st.composite
def _collision_case(draw, kinds=("point",), formation=False, mixed=False):
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    dt = float(rng.choice([0.01, 0.05, 0.2]))
    d = float(rng.uniform(0.05, 0.5))
    dc = d * float(rng.uniform(1.05, 2.0))
    n_free = int(rng.integers(2, 25))
    q = _crowd(rng, n_free, d, float(rng.uniform(1.0, 4.0)) * d * np.sqrt(n_free))
    names = [f"C{k}" for k in range(n_free)]
    trees = [qf.FormationGraph(lead=nm, goal=tuple(p + rng.normal(0, 3.0, 2)))
             for nm, p in zip(names, q)]
    cons: list = []
    if formation:                                   # a formation with range constraints
        k = int(rng.integers(2, 6))
        fn, fq, fc, offsets, goal, _ = random_team(rng, k)
        fq = fq + q.mean(axis=0) - fq.mean(axis=0) + rng.normal(0, d, 2)
        keep = np.ones(n_free, dtype=bool)
        for p in fq:
            keep &= np.linalg.norm(q - p, axis=1) > d
        assume(_smallest_pair(fq) > d)
        q = np.concatenate([q[keep], fq])
        names = [nm for nm, kp in zip(names, keep) if kp] + fn
        trees = [t for t, kp in zip(trees, keep) if kp] + [
            qf.FormationGraph(lead="R0", goal=goal, edges=offsets)]
        cons = fc
    n = len(names)
    vmax = float(rng.uniform(0.05, 2.0))
    if mixed:
        robot = {nm: random_model(rng, str(rng.choice(kinds)), float(rng.uniform(0.05, 2.0)),
                                  dt) for nm in names}
    else:
        robot = random_model(rng, str(rng.choice(kinds)), vmax, dt)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", qf.QPFormationWarning)
            sc = qf.Scenario(formation=trees, constraints=qf.ConstraintGraph(cons),
                             initial={nm: tuple(p) for nm, p in zip(names, q)},
                             robot=robot, duration=10.0, dt=dt,
                             headings={nm: float(h) for nm, h in
                                       zip(names, rng.uniform(-np.pi, np.pi, n))},
                             collisions=Collisions(d, dc, sidestep=float(
                                 rng.choice([0.0, 1.75]))))
    except qf.errors.ConditionOneError:
        assume(False)
    factor = rng.choice([0.0, 1.0, -1.0], size=n)
    factor = np.where(factor < 0, rng.uniform(0, 1, size=n), factor)
    gain = float(rng.uniform(0.2, 5.0))
    gamma = float(rng.choice([1.0, 0.5, 0.1, rng.uniform(0.01, 1.0)]))
    return sc, factor, gain, gamma


def _check_one_step(sc, factor, gain, gamma):
    q = sc.initial_positions()
    g0 = sc.network.constraint_values(q)
    assume((g0 <= 0).all())
    d = sc.collisions.min_distance
    state = sc.robot.initial_state(q, sc.initial_headings())
    controller = qf.QPSafetyFilter(gain=gain, safety="sampled", gamma=gamma)
    out = control_step(sc, controller, q)
    step = sc.robot.step(state, out.u, sc.dt, factor)
    q1 = step.state[:, :2]
    g1 = sc.network.constraint_values(q1)
    assert (g1 <= 0).all(), f"g(k+1) = {g1.max()} from g(k) = {g0[np.argmax(g1)]}"
    assert _smallest_pair(q1) > d, f"two robots {_smallest_pair(q1)} m apart, d = {d}"
    # the lemma: a pair the search leaves out ends the step farther apart than d
    radius = row_plan(sc.network, controller.options, sc.dt).collision_radius
    a, b = close_pairs(q, radius)
    found = set(zip(a.tolist(), b.tolist()))
    n = len(q)
    for i in range(n):
        for j in range(i + 1, n):
            if (i, j) not in found:
                assert np.linalg.norm(q1[i] - q1[j]) > d
    return out


@settings(max_examples=300, deadline=None)
@given(_collision_case())
def test_one_step_keeps_every_pair_apart(case):
    _check_one_step(*case)


@settings(max_examples=150, deadline=None)
@given(_collision_case(formation=True))
def test_one_step_keeps_every_pair_apart_and_the_formation_constraints(case):
    _check_one_step(*case)


@settings(max_examples=150, deadline=None)
@given(_collision_case(kinds=("unicycle", "car"), formation=True))
def test_one_step_keeps_every_pair_of_turning_robots_apart(case):
    _check_one_step(*case)


@settings(max_examples=150, deadline=None)
@given(_collision_case(kinds=KINDS, formation=True, mixed=True))
def test_one_step_keeps_every_pair_of_a_mixed_team_apart(case):
    _check_one_step(*case)


def _head_on(n=2, gap=1e-3):
    """Two robots ``d + gap`` apart, each with its goal behind the other."""
    d = 0.4
    init = {"A": (0.0, 0.0), "B": (d + gap, 0.0)}
    trees = [qf.FormationGraph(lead="A", goal=(5.0, 0.0)),
             qf.FormationGraph(lead="B", goal=(-5.0, 0.0))]
    return init, trees, d


def test_without_the_pairs_two_robots_heading_for_each_other_touch():
    """The test above can fail: the same filter without ``Collisions`` lets them meet."""
    init, trees, d = _head_on()
    bare = qf.Scenario(trees, [], init, robot=qf.SingleIntegrator(1.0), dt=0.05, duration=1.0)
    kept = bare.replace(collisions=Collisions(d, 0.6))
    for sc, touches in ((bare, True), (kept, False)):
        r = qf.simulate(sc, qf.QPSafetyFilter(safety="sampled"))
        gap = np.linalg.norm(r.positions[:, 0] - r.positions[:, 1], axis=1).min()
        assert bool(gap <= d) is touches, gap


def test_a_pair_found_late_is_still_kept():
    """Robots that start far apart (no pair at the start) are kept apart when they meet."""
    init = {f"R{k}": (3.0 * k, 0.0) for k in range(4)}
    trees = [qf.FormationGraph(lead=f"R{k}", goal=(9.0 - 3.0 * k, 0.0)) for k in range(4)]
    sc = qf.Scenario(trees, [], init, robot=qf.SingleIntegrator(1.0), dt=0.05,
                     duration=12.0, collisions=Collisions(0.4, 0.6))
    assert not len(close_pairs(sc.initial_positions(), 1.0)[0])
    r = qf.simulate(sc, qf.QPSafetyFilter(safety="sampled"))
    assert min(_smallest_pair(p) for p in r.positions) > 0.4


def test_the_search_radius_covers_the_travel_and_the_margin():
    col = Collisions(0.4, 0.45)
    assert col.search_radius(0.05, 1.0) == pytest.approx(0.4 + 0.1 + 1e-6)
    assert col.search_radius(0.05, 1.0, margin=0.02) == pytest.approx(0.54 + 1e-6)
    assert Collisions(0.4, 2.0).search_radius(0.05, 1.0) == pytest.approx(2.0 + 1e-6)


def test_a_row_of_a_pair_names_the_other_robot():
    init, trees, d = _head_on()
    sc = qf.Scenario(trees, [], init, robot=qf.SingleIntegrator(1.0), dt=0.05, duration=1.0,
                     collisions=Collisions(d, 0.6))
    prob = qf.qp.build(sc.network, qf.model.perfect_views(sc.network, sc.initial_positions()),
                       "A", dt=0.05, safety="sampled")
    assert "collision with 'B'" in prob.labels
