"""``Collisions``, several formation trees in one scenario, the neighbour search, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qpformation as qf
from qpformation.errors import BatchError, CollisionStartError, SensingRadiusError
from qpformation.model.collisions import Collisions, close_pairs, sidestep
from qpformation.model.network import Network


def _two(collisions=None, gap=1.0):
    init = {"A": (0.0, 0.0), "B": (gap, 0.0)}
    trees = [qf.FormationGraph(lead="A", goal=(5.0, 0.0)),
             qf.FormationGraph(lead="B", goal=(-5.0, 0.0))]
    return qf.Scenario(trees, [], init, robot=qf.SingleIntegrator(1.0), dt=0.05,
                       duration=1.0, collisions=collisions)


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 60), st.floats(0.01, 3.0))
def test_close_pairs_are_the_brute_force_pairs(seed, n, radius):
    q = np.random.default_rng(seed).uniform(0, 5, (n, 2))
    a, b = close_pairs(q, radius)
    want = [(i, j) for i in range(n) for j in range(i + 1, n)
            if np.linalg.norm(q[i] - q[j]) <= radius]
    assert list(zip(a.tolist(), b.tolist())) == want


@pytest.mark.parametrize("kw, culprit", [
    ({"min_distance": 0.0, "critical_distance": 0.5}, "min_distance"),
    ({"min_distance": -0.1, "critical_distance": 0.5}, "min_distance"),
    ({"min_distance": 0.4, "critical_distance": 0.4}, "critical_distance"),
    ({"min_distance": 0.4, "critical_distance": 0.3}, "critical_distance"),
    ({"min_distance": 0.4, "critical_distance": 0.6, "sidestep": -1.0}, "sidestep"),
    ({"min_distance": 0.4, "critical_distance": 0.6, "sensing_radius": 0.0}, "sensing_radius"),
])
def test_bad_collisions_are_named(kw, culprit):
    with pytest.raises(qf.InvalidInputError, match=culprit):
        Collisions(**kw)


def test_robots_that_start_overlapping_are_named():
    with pytest.raises(CollisionStartError, match="'A' and 'B' start 0.3 m apart"):
        _two(Collisions(0.4, 0.6), gap=0.3)


def test_a_sensing_radius_too_short_for_the_guarantee_is_refused():
    sc = _two(Collisions(0.4, 0.45, sensing_radius=0.45))
    with pytest.raises(SensingRadiusError, match="0.500001 m"):   # 0.4 + 2 × 0.05 × 1
        qf.simulate(sc, qf.QPSafetyFilter(safety="sampled"))
    r = qf.simulate(sc.replace(collisions=Collisions(0.4, 0.45, sensing_radius=0.51)),
                    qf.QPSafetyFilter(safety="sampled"))
    assert len(r.t) == 21


@pytest.mark.parametrize("controller", [
    qf.ClosedFormSwitching(), qf.QPSafetyFilter(), qf.CentralisedQP()])
def test_controllers_that_cannot_keep_collisions_refuse_them(controller):
    with pytest.raises(qf.InvalidInputError, match="does not keep the scenario's Collisions"):
        qf.simulate(_two(Collisions(0.4, 0.6)), controller)


def test_a_union_of_networks_with_collisions_is_refused():
    net = _two(Collisions(0.4, 0.6)).network
    with pytest.raises(BatchError, match="collisions"):
        Network.union([net, net])


def test_several_trees_make_several_teams():
    sc = qf.scenarios.paper_fig1()
    base = sc.formation
    extra = qf.FormationGraph(lead="S", goal=(10.0, 10.0), edges=[("S", "T", (1.0, 0.0))])
    init = {**sc.initial, "S": (10.0, 0.0), "T": (11.0, 0.0)}
    two = qf.Scenario([base, extra], sc.constraints, init, duration=2.0)
    net = two.network
    assert list(net.robots[k] for k in net.leads) == [base.lead, "S"]
    assert net.goal.shape == (2, 2)
    assert [len(rows) for rows, _ in net.teams()] == [len(sc.robots), 2]
    r = qf.simulate(two, qf.ClosedFormSwitching())
    alone = qf.simulate(sc.replace(duration=2.0), qf.ClosedFormSwitching())
    np.testing.assert_array_equal(r.positions[:, :len(sc.robots)], alone.positions)


def test_a_robot_in_two_trees_is_named():
    a = qf.FormationGraph(lead="A", goal=(1.0, 0.0), edges=[("A", "B", (1.0, 0.0))])
    b = qf.FormationGraph(lead="B", goal=(1.0, 0.0))
    with pytest.raises(qf.errors.GraphError, match="'B' is in two formation trees"):
        qf.Scenario([a, b], [], {"A": (0.0, 0.0), "B": (1.0, 0.0)})


def test_a_world_takes_one_tree():
    world = qf.SphereWorld(bounds=((0.0, 0.0), 20.0), obstacles=[((5.0, 5.0), 1.0)])
    trees = [qf.FormationGraph(lead="A", goal=(1.0, 0.0)),
             qf.FormationGraph(lead="B", goal=(2.0, 0.0))]
    with pytest.raises(qf.InvalidInputError, match="one formation tree"):
        qf.Scenario(trees, [], {"A": (0.0, 0.0), "B": (1.0, 1.0)}, world=world)


def test_sidestep_turns_only_a_robot_with_a_critical_neighbour_ahead_clockwise():
    col = Collisions(0.4, 0.6, sidestep=1.0)
    q = np.array([[0.0, 0.0], [0.5, 0.0], [5.0, 0.0], [5.0, 0.45]])
    u = np.array([[1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [1.0, 0.0]])
    out = sidestep(u, q, close_pairs(q, 0.6), col)
    w = (0.6 - 0.5) / 0.2                                         # A sees B 0.5 m ahead
    np.testing.assert_allclose(out[0], [np.cos(w), -np.sin(w)])
    np.testing.assert_allclose(out[1], u[1])                      # B: A is behind it
    np.testing.assert_allclose(out[2], u[2])                      # C: D is behind it
    np.testing.assert_allclose(out[3], u[3])                      # D: C is beside it
    assert sidestep(u, q, close_pairs(q, 0.6), Collisions(0.4, 0.6)) is u


def test_a_run_of_several_teams_saves_loads_and_batches(tmp_path):
    sc = qf.scenarios.crossing(n=4, distance=2.0, duration=3.0)
    r = qf.simulate(sc, qf.QPSafetyFilter(safety="sampled"))
    back = qf.SimResult.load(r.save(tmp_path / "run.npz"))
    assert back.is_lead.all() and back.goal.shape == (4, 2)
    np.testing.assert_equal(qf.metrics.summary(back), qf.metrics.summary(r))
    bare = sc.replace(collisions=None)
    one = qf.simulate(bare, qf.ClosedFormSwitching())
    both = qf.simulate_batch([bare, bare], qf.ClosedFormSwitching())
    for b in both:
        np.testing.assert_array_equal(b.positions, one.positions)
        assert qf.metrics.summary(b)["teams"] == 4


def test_crowd_metrics_count_overlaps_arrivals_and_deadlocks():
    sc = qf.scenarios.crossing(n=2, distance=2.0, duration=12.0)
    r = qf.simulate(sc.replace(collisions=None), qf.ClosedFormSwitching())
    s = qf.metrics.crowd_summary(r)
    assert s["teams"] == 2 and s["teams_at_goal"] == 2 and s["deadlocked"] == 0
    assert "overlaps" not in s                      # no Collisions: no pair metric
    r = qf.simulate(sc, qf.QPSafetyFilter(safety="sampled"))
    s = qf.metrics.crowd_summary(r)
    assert s["overlaps"] == 0 and s["min_pair_distance"] > 0.4
    smallest, overlaps = qf.metrics.pair_distances(r, 3.0)     # every sample: one pair < 3 m
    assert (overlaps[smallest < 3.0] == 1).all() and overlaps.sum() > 0
