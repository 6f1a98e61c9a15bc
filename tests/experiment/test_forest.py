"""Random forests of obstacles: the experiment format's random worlds and collision pairs,
the per-kind safety metrics, and the shipped ``forest`` experiment on a few instances."""

from __future__ import annotations

import re

import numpy as np
import pytest

import qpformation as qf
from qpformation.analysis import metrics
from qpformation.controllers import controller_names
from qpformation.experiment import SHIPPED_DIR, load_experiment, parse_experiment
from qpformation.experiment.runs import run_chunk
from qpformation.experiment.summary import comparison_table, runs_frame, summarise

FOREST = SHIPPED_DIR / "forest.toml"
TEXT = FOREST.read_text()


def _pairs(q: np.ndarray) -> np.ndarray:
    return np.linalg.norm(q[:, None, :] - q[None, :, :], axis=-1)


# --------------------------------------------------------------------------- random_tree

def test_min_separation_keeps_every_setpoint_pair_apart() -> None:
    changed = 0
    for seed in range(30):
        plain = qf.scenarios.random_tree(10, seed=seed)
        sep = qf.scenarios.random_tree(10, seed=seed, min_separation=0.7)
        d = _pairs(np.array(list(sep.formation.setpoints((0.0, 0.0)).values())))
        assert d[np.triu_indices(10, 1)].min() >= 0.7
        d0 = _pairs(plain.initial_positions())[np.triu_indices(10, 1)].min()
        same = np.array_equal(plain.initial_positions(), sep.initial_positions())
        assert same == (d0 >= 0.7)               # a tree that already keeps it is drawn alike
        changed += not same
    assert changed > 0


def test_min_separation_bad_values_are_named() -> None:
    with pytest.raises(qf.InvalidInputError, match="min_separation .* smaller than spacing"):
        qf.scenarios.random_tree(5, min_separation=1.0)
    with pytest.raises(qf.InvalidInputError, match="random_tree: min_separation"):
        qf.scenarios.random_tree(5, min_separation=-0.1)


# --------------------------------------------------------------------------- the format

def test_random_worlds_keep_their_promises() -> None:
    ex = load_experiment(FOREST)
    spec = ex._sweep.world
    assert spec is not None and spec.keep_out is not None
    worlds = []
    for k in range(6):
        sc = ex.scenario(k)
        nav = sc.network.navigation[0]
        w = nav.world
        worlds.append(w.obstacles)
        assert spec.obstacles[0] <= len(w.obstacles) <= spec.obstacles[1]
        c, r = w.centers[1:], w.radii[1:]
        assert np.all((r >= spec.radius[0]) & (r <= spec.radius[1]))
        apart = _pairs(c) - r[:, None] - r[None, :]
        assert apart[np.triu_indices(len(r), 1)].min() >= spec.gap
        (c0, r0) = w.bounds
        assert np.all(np.linalg.norm(c - c0, axis=1) + r + spec.gap <= r0 + 1e-12)
        sp = sc.formation.setpoints()
        keep = np.vstack([sc.initial_positions(), [sp[rb] for rb in sc.robots]])
        edge = np.linalg.norm(keep[:, None, :] - c[None], axis=-1) - r[None]
        assert edge.min() >= spec.clearance
        assert not len(nav.spurious_minima())
        obs = [x for x in sc.constraints if isinstance(x, qf.ObstacleConstraint)]
        assert sorted((o.robot, o.center) for o in obs) == sorted(
            (rb, oc) for rb in sc.robots for oc, _ in w.obstacles)
        assert all(o.critical_radius == pytest.approx(o.radius + spec.keep_out) for o in obs)
    assert len({tuple(w) for w in worlds}) == len(worlds)            # a world per instance
    again = load_experiment(FOREST).scenario(3).network.navigation[0]
    assert again == ex.scenario(3).network.navigation[0]              # seeded


def test_collision_pairs_are_the_pairs_that_start_close() -> None:
    ex = load_experiment(FOREST)
    within = float(re.search(r"within = ([\d.]+)", TEXT).group(1))  # type: ignore[union-attr]
    for k in range(5):
        sc = ex.scenario(k)
        q = sc.initial_positions()
        d = _pairs(q)
        want = {(sc.robots[i], sc.robots[j]) for i in range(len(q)) for j in range(i + 1, len(q))
                if d[i, j] <= within}
        got = {(c.source, c.target) for c in sc.constraints
               if isinstance(c, qf.CollisionConstraint)}
        assert got == want and got


HEAD = """
[experiment]
name = "w"
[[controllers]]
name = "closed-form"
[scenario]
builtin = "random_tree"
goal_distance = 5.0
min_separation = 0.6
"""


@pytest.mark.parametrize("extra, match", [
    ('[scenario.world]\nbounds = [[0.0, 0.0], 9.0]\n[sweep]\ninstances = 2\nrobots = [3, 4]\n'
     '[sweep.world]\nobstacles = 2\nradius = 0.3\n',
     r"sweep.world: give either scenario.world .* or sweep.world"),
    ('[sweep]\nrobots = [3, 4]\n[sweep.world]\nobstacles = -1\nradius = 0.3\n',
     r"sweep.world.obstacles: must be >= 0"),
    ('[sweep]\nrobots = [3, 4]\n[sweep.world]\nobstacles = 2\nradius = [0.8, 0.3]\n',
     r"sweep.world.radius: expected low <= high"),
    ('[sweep]\nrobots = [3, 4]\n[sweep.world]\nobstacles = 2\n',
     r"sweep.world.radius: missing key"),
    ('[sweep]\nrobots = [3, 4]\n[sweep.world]\nobstacles = 2\nradius = 0.3\nclearance = 0.4\n'
     'keep_out = 0.5\n', r"sweep.world.keep_out: must be smaller than sweep.world.clearance"),
    ('[sweep]\nrobots = [3, 4]\n[sweep.world]\nobstacles = 2\nradius = 0.3\nattempts = 0\n',
     r"sweep.world.attempts: must be >= 1"),
    ('[sweep]\nrobots = [3, 4]\n[sweep.world]\nobstacles = 2\nradius = 0.3\ngaps = 0.1\n',
     r"sweep.world.gaps: unknown key; did you mean 'gap'"),
    ('[sweep]\nrobots = [3, 4]\n[sweep.world]\nobstacles = 200\nradius = 2.0\n',
     r"sweep.world: instance 0: obstacle \d+ of 200 found no place in 1000 draws"),
    ('[sweep]\nrobots = [3, 4]\n[sweep.world]\nobstacles = 3\nradius = 0.9\nkappa = 0.5\n'
     'attempts = 1\n', r"sweep.world: instance 0: no world of 1 drawn .* kappa = 0.5"),
    ('[scenario.collisions]\nwithin = 1.0\nmin_distance = 0.5\ncritical_distance = 0.4\n'
     'n = 4\n', r"scenario.collisions.critical_distance: must be larger than min_distance"),
    ('[scenario.collisions]\nwithin = 0.3\nmin_distance = 0.2\ncritical_distance = 0.4\n'
     'n = 4\n', r"scenario.collisions.within: must be at least critical_distance"),
    ('[scenario.collisions]\nwithin = 2.5\nmin_distance = 1.2\ncritical_distance = 1.25\n'
     'n = 6\n', r"scenario.collisions: robots 'R\d+' and 'R\d+' start [\d.]+ m apart, "
                r"within min_distance"),
    ('[scenario.collisions]\nwithin = -1\nmin_distance = 0.2\ncritical_distance = 0.4\n'
     'n = 4\n', r"scenario.collisions.within: must be > 0"),
    ('[scenario.collisions]\nmin_distance = 0.2\ncritical_distance = 0.4\nn = 4\n',
     r"scenario.collisions.within: missing key"),
])
def test_bad_random_worlds_and_collision_tables_are_named(extra: str, match: str) -> None:
    if extra.startswith("[scenario.collisions]"):
        head, _, n = extra.rpartition("n = ")
        text = HEAD + f"n = {n}" + head
    else:
        text = HEAD + extra
    with pytest.raises(qf.errors.ExperimentError, match=match):
        parse_experiment(text, source="w.toml")


# --------------------------------------------------------------------------- metrics

def test_per_kind_counts_come_from_the_run() -> None:
    ex = load_experiment(FOREST)
    sc = ex.scenario(2)
    res = qf.simulate(sc, qf.ClosedFormSwitching(), seed=ex.seed_of(2))
    out = metrics.summary(res)
    g = res.constraint_values
    for key, cls in ((("range_violations", qf.RangeConstraint),
                      ("obstacle_hits", qf.ObstacleConstraint),
                      ("collisions", qf.CollisionConstraint))):
        cols = [isinstance(c, cls) for c in sc.constraints]
        assert out[key] == int((g[:, cols] > 0).sum())
    assert out["range_violations"] + out["obstacle_hits"] + out["collisions"] \
        == out["broken_steps"]
    w = sc.network.navigation[0].world
    q = res.positions.reshape(-1, 2)
    edge = np.linalg.norm(q[:, None] - w.centers[None, 1:], axis=-1) - w.radii[None, 1:]
    assert out["min_obstacle_clearance"] == pytest.approx(edge.min(), abs=1e-9)
    pairs = [(sc.robots.index(c.source), sc.robots.index(c.target)) for c in sc.constraints
             if isinstance(c, qf.CollisionConstraint)]
    dmin = min(np.linalg.norm(res.positions[:, i] - res.positions[:, j], axis=1).min()
               for i, j in pairs)
    assert out["min_pair_distance"] == pytest.approx(dmin, abs=1e-12)
    assert out["lead_at_goal"] == int(np.isfinite(out["lead_time_to_goal"]))
    line = qf.scenarios.paper_line()
    plain = metrics.summary(qf.simulate(line, qf.ClosedFormSwitching()))
    assert plain["obstacle_hits"] == plain["collisions"] == 0
    assert np.isnan(plain["min_obstacle_clearance"]) and np.isnan(plain["min_pair_distance"])


# --------------------------------------------------------------------------- the experiment

#: The controllers qpformation ships (those tests register come and go).
SHIPPED_CONTROLLERS = {"closed-form", "qp-central", "qp-cvxpy", "qp-exact", "qp-osqp",
                       "qp-qpsolvers"}


def test_forest_compares_every_controller_the_slow_ones_on_its_first_instances() -> None:
    ex = load_experiment(FOREST)
    assert SHIPPED_CONTROLLERS <= set(controller_names())
    assert {c.name.partition(":")[0] for c in ex.controllers} == SHIPPED_CONTROLLERS
    limited = {c.label: c.instances for c in ex.controllers if c.instances < ex.instances}
    assert set(limited) == {"qp-central", "qp-cvxpy"}
    assert len(set(limited.values())) == 1       # the same instances: compared exactly
    assert ex.runs == (len(ex.controllers) - 2) * ex.instances + sum(limited.values())


def test_sampled_filter_keeps_every_kind_on_forest_instances() -> None:
    """With exact views the sampled filter breaks no constraint of any kind."""
    ex = load_experiment(FOREST)
    labels = [c.label for c in ex.controllers]
    assert {"closed-form", "qp-exact", "qp-exact:sampled", "qp-osqp:sampled"} <= set(labels)
    instances = [0, 1, 2]
    rows = []
    for label in ("closed-form", "qp-exact:sampled"):
        rows += [row for _, row, _ in run_chunk(ex, label, instances)]
    sampled = [r for r in rows if r["controller"] == "qp-exact:sampled"]
    closed = [r for r in rows if r["controller"] == "closed-form"]
    assert all(r["status"] == "ok" for r in rows)
    for r in sampled:
        assert r["range_violations"] == r["obstacle_hits"] == r["collisions"] == 0
        assert r["max_g"] <= 0.0 and r["lead_at_goal"] == 1
    # the instances are not trivial: the closed form breaks some constraint on them, and
    # the sampled filter comes within the critical band of some obstacle
    assert sum(r["broken_steps"] for r in closed) > 0
    assert min(r["min_obstacle_clearance"] for r in sampled) < 0.3
    runs = runs_frame(rows)
    table = comparison_table(runs, summarise(runs), ["closed-form", "qp-exact:sampled"], True)
    for key in ("range_violations", "obstacle_hits", "collisions", "lead_at_goal",
                "lead_time_to_goal"):
        assert re.search(rf"^{key}\s", table, re.M), key


def test_batched_forest_runs_equal_lone_runs_bit_for_bit() -> None:
    """Each lead in its own world, all leads in one pass: a batch changes no bit."""
    ex = load_experiment(FOREST)
    scs = [ex.scenario(k).replace(duration=20.0) for k in range(3)]
    seeds = [ex.seed_of(k) for k in range(3)]
    for label in ("closed-form", "qp-exact:sampled"):
        lone = [qf.simulate(s, ex.controller(label).make(), seed=sd) for s, sd in zip(scs, seeds)]
        batch = qf.simulate_batch(scs, ex.controller(label).make(), seeds=seeds)
        for a, b in zip(lone, batch):
            assert np.array_equal(a.positions, b.positions) and np.array_equal(a.modes, b.modes)
