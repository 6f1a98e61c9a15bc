"""The centralised team QP: against references, its rows, its guarantee, its faults, bad input."""

from __future__ import annotations

import dataclasses
import sys
import warnings

import numpy as np
import pytest
from support import check_sampled

import qpformation as qf
from qpformation.controllers import control_step, perfect_views
from qpformation.controllers.central import central_optimum
from qpformation.laws import team_terms
from qpformation.qp.registry import make_team_solver
from qpformation.qp.team import build_central
from qpformation.qp.team_solvers import solve_central

QP = qf.qp.QPStatus


def _tree(n, seed, jitter=0.3, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.QPFormationWarning)
        return qf.scenarios.random_tree(n, seed=seed, jitter=jitter, **kw)


def _states(count=12, jitter=0.3):
    """Random trees of 4-25 robots at jittered positions that put some constraints in a row."""
    out = []
    for seed in range(200):
        n = 4 + seed % 22
        sc = _tree(n, seed, jitter)
        views = perfect_views(sc.network, sc.initial_positions())
        out.append((sc, views))
        if len(out) == count:
            break
    return out


@pytest.mark.parametrize("safety", ["paper", "sampled"])
def test_osqp_matches_clarabel_and_cvxpy_and_holds_every_row(safety):
    compared = 0
    for sc, views in _states(30, jitter=0.3 if safety == "paper" else 0.45):
        net = sc.network
        sol = {}
        for be in ("osqp", "clarabel", "cvxpy"):
            c = qf.CentralisedQP(safety=safety, backend=be)
            c.reset(net, sc.dt)
            pr = c.problem(net, views)
            res = solve_central(pr, c._solver, "relax", net)
            sol[be] = (pr, res)
        pr, res = sol["osqp"]
        if res.status == QP.SKIPPED:
            continue
        compared += 1
        # its rows hold after the step, to 1e-9
        assert res.solved.violation(res.u) <= 1e-9
        for be in ("clarabel", "cvxpy"):
            pr_b, res_b = sol[be]
            assert res_b.status == res.status
            assert res_b.solved.violation(res_b.u) <= 1e-9
            # interior-point references approach a vertex optimum (ū on a polygon
            # vertex) to about the square root of their tolerance
            np.testing.assert_allclose(res.u, res_b.u, atol=1e-4)
            fo, fb = res.solved.objective(res.u), res_b.solved.objective(res_b.u)
            assert fo <= fb + 1e-10
            assert fb - fo <= 1e-8
    assert compared >= 6


def _fences(seed, n=6, vmax=100.0):
    """Robots each kept inside a disc around a fixed point: g depends on the target only."""
    rng = np.random.default_rng(seed)
    names = [f"R{k}" for k in range(n)]
    edges = [(names[k - 1], names[k], (0.0, -1.0)) for k in range(1, n)]
    fg = qf.FormationGraph(lead=names[0], goal=(0.0, 3.0), edges=edges)
    cons = []
    centres = {}
    for k in range(n):
        c = np.array([0.0, 3.0 - k]) + rng.uniform(-0.3, 0.3, size=2)   # around its set-point
        centres[names[k]] = c
        cons.append(qf.ConvexConstraint(
            names[(k + 1) % n], names[k],
            g=lambda qs, qt, c=c: float(np.sum((qt - c) ** 2) - 1.0),
            grad_source=lambda qs, qt: np.zeros(2),
            grad_target=lambda qs, qt, c=c: 2.0 * (qt - c),
            threshold=-0.6, curvature=2.0))
    q = {r: centres[r] + rng.uniform(-0.95, 0.95, size=2) / np.sqrt(2) for r in names}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.QPFormationWarning)
        try:
            sc = qf.Scenario(formation=fg, constraints=qf.ConstraintGraph(cons), initial=q,
                             robot=qf.SingleIntegrator(max_speed=vmax), duration=1.0,
                             dt=0.05)
        except qf.QPFormationError:
            return None, None
    return sc, np.array([q[r] for r in names])


def test_reduces_to_the_per_robot_filter_when_no_robot_shares_a_row():
    """With ∂g/∂q_source = 0 on every constraint and no binding speed limit, the team QP
    separates into the per-robot paper filter's QPs."""
    checked = 0
    for seed in range(40):
        sc, q = _fences(seed)
        if sc is None:
            continue
        out_c = control_step(sc, qf.CentralisedQP(), q)
        out_p = control_step(sc, qf.QPSafetyFilter(backend="exact"), q)
        if not (out_c.info["status"] != int(QP.SKIPPED)).any():
            continue
        checked += 1
        np.testing.assert_allclose(out_c.u, out_p.u, atol=1e-7)
    assert checked >= 5


def test_cost_not_above_the_per_robot_sampled_commands_where_they_are_feasible():
    """Per-robot sampled commands within the speed disc, from QPs solved as built, keep
    every joint row (a joint row is the sum of the two per-robot rows), so the central
    optimum with the disc as its speed limit costs no more."""
    feasible = 0
    for sc, views in _states(80, jitter=0.3):
        net = sc.network
        dec = qf.QPSafetyFilter(backend="exact", safety="sampled")
        dec.reset(net, sc.dt)
        out = dec.compute(net, views)
        cen = qf.CentralisedQP(safety="sampled", backend="clarabel", speed="disc")
        cen.reset(net, sc.dt)
        pr = cen.problem(net, views)
        if not pr.in_qp.any():
            continue
        res = solve_central(pr, cen._solver, "relax", net)
        inq = out.info["status"] != int(QP.SKIPPED)
        speed_ok = np.all(np.linalg.norm(out.u[inq], axis=1) <= net.max_speed * (1 + 1e-9))
        as_built = np.isin(out.info["status"], [int(QP.SKIPPED), int(QP.OPTIMAL)]).all()
        sat = out.u * np.minimum(1.0, net.max_speed / np.maximum(
            np.linalg.norm(out.u, axis=1), 1e-300))[:, None]
        if as_built and speed_ok and (out.info["scale"] == 1).all():
            assert pr.violation(sat) <= 1e-9
            assert res.status == QP.OPTIMAL
            assert pr.objective(res.u) <= pr.objective(sat) + 1e-8
            feasible += 1
    assert feasible >= 4


def test_sampled_guarantee_with_every_robot_free():
    runs = 0
    filtered = 0
    for seed in range(40):
        sc = _tree(8, seed, jitter=0.35, duration=10.0)
        if (sc.network.constraint_values(sc.initial_positions()) > 0).any():
            continue
        res = qf.simulate(sc, qf.CentralisedQP(safety="sampled"))
        rep = check_sampled(res)          # g <= 0 at every sample; eq. 3 where skipped
        if rep.filtered:
            runs += 1
            filtered += rep.filtered
        if runs == 5:
            break
    assert runs >= 3 and filtered > 0


def test_joint_rows_hold_on_the_applied_motion_with_every_robot_free():
    """The speed polygon keeps the QP's commands within the limit: the model does not
    rescale them, so every joint row holds for the motion itself."""
    sc = _tree(15, 3, jitter=0.25, duration=5.0)
    c = qf.CentralisedQP(safety="paper")
    res = qf.simulate(sc, c)
    inq = res.info["status"][:-1] != int(QP.SKIPPED)
    assert inq.any()
    np.testing.assert_allclose(res.velocities[:-1][inq], res.commands[:-1][inq], atol=1e-12)
    assert c.setups == 1                 # one problem for the whole run, updated each step


def test_faults_break_the_joint_plan_on_the_papers_line():
    """Measured: with R3 stopped for 7 s the central plan (which has R3 close in) breaks
    R3's range constraint under both conditions; the per-robot sampled filter does not."""
    sc = qf.scenarios.paper_line()
    central = qf.metrics.summary(qf.simulate(sc, qf.CentralisedQP(safety="sampled")))
    paper = qf.metrics.summary(qf.simulate(sc, qf.CentralisedQP(safety="paper")))
    per_robot = qf.metrics.summary(qf.simulate(sc, qf.QPSafetyFilter(safety="sampled")))
    assert central["max_g"] > 0 and central["broken_steps"] > 0
    assert paper["max_g"] > 0
    assert per_robot["max_g"] <= 0
    # and with no fault every controller keeps every constraint
    free = dataclasses.replace(sc, faults=[])
    for safety in ("paper", "sampled"):
        assert qf.metrics.summary(qf.simulate(free, qf.CentralisedQP(safety=safety)))[
            "max_g"] <= 0


def test_a_common_slowdown_keeps_the_sampled_guarantee():
    """Every robot slowed by the same factor scales the joint move alike: still safe."""
    base = _tree(10, 1, jitter=0.2, duration=10.0)
    faults = [qf.Slow(r, start=1.0, duration=5.0, factor=0.4) for r in base.robots]
    sc = dataclasses.replace(base, faults=faults)
    res = qf.simulate(sc, qf.CentralisedQP(safety="sampled"))
    assert (res.constraint_values <= 0).all()


def _fence(source, target, centre, r):
    c = np.asarray(centre, dtype=float)
    return qf.ConvexConstraint(source, target,
                               g=lambda qs, qt: float(np.sum((qt - c) ** 2) - r * r),
                               grad_source=lambda qs, qt: np.zeros(2),
                               grad_target=lambda qs, qt: 2.0 * (qt - c),
                               threshold=-0.1, curvature=2.0)


def _torn():
    """B outside two disjoint fences at once: the recovery rows pull it both ways.

    (Condition (1) cannot hold for such a team, so the network is compiled directly.)
    """
    fg = qf.FormationGraph(lead="A", goal=(0.0, 5.0), edges=[("A", "B", (0.0, -1.0))])
    cg = qf.ConstraintGraph([_fence("A", "B", (0.0, 0.0), 0.5),
                             _fence("A", "B", (2.0, 0.0), 0.5)])
    net = qf.model.Network.compile(("A", "B"), fg, cg, 0.2)
    return net, perfect_views(net, np.array([[0.0, 3.0], [1.0, 0.0]]))


def _step(net, views, **kw):
    c = qf.CentralisedQP(**kw)
    c.reset(net, 0.05)
    return c.compute(net, views)


def test_infeasible_policies():
    net, views = _torn()
    with pytest.raises(qf.InfeasibleQP, match=r"A->B"):
        _step(net, views, on_infeasible="raise")
    out = _step(net, views, on_infeasible="stop")
    assert out.info["status"][1] == int(QP.STOPPED) and out.info["stopped"][1]
    np.testing.assert_array_equal(out.u[1], 0.0)
    assert out.info["status"][0] == int(QP.SKIPPED)       # A is in no row
    out = _step(net, views, on_infeasible="relax")
    assert out.info["status"][1] == int(QP.RELAXED_RATES) and out.info["relaxed"][1]
    # the relaxed rows (ġ ≤ 0 for both fences) hold: B does not drift further out
    for c in ((0.0, 0.0), (2.0, 0.0)):
        assert 2 * (views.own[1] - np.array(c)) @ out.u[1] <= 1e-9


def test_experiment_name_and_params():
    c = qf.controllers.make_controller("qp-central", safety="sampled")
    assert isinstance(c, qf.CentralisedQP) and c.safety == "sampled" and c.name == "qp-central"
    c = qf.controllers.make_controller("qp-central:clarabel", speed="disc")
    assert c.backend == "clarabel"
    assert c.params()["speed"] == "disc" and c.params()["backend"] == "clarabel"


def test_central_optimum_on_a_runs_states():
    sc = qf.scenarios.paper_line()
    res = qf.simulate(sc, qf.CentralisedQP(safety="sampled"))
    k, opt = central_optimum(res, sc, "sampled", every=50)
    # on its own states the central optimum is the run's own price
    np.testing.assert_allclose(opt, qf.metrics.price_of_safety(res)[k], atol=1e-9)
    np.testing.assert_allclose(res.info["deviation"].sum(axis=1),
                               qf.metrics.price_of_safety(res), atol=1e-12)


@pytest.mark.parametrize("kw, match", [
    ({"backend": "gurobi"}, "backend: unknown team QP backend 'gurobi'"),
    ({"backend": 3}, "backend must be a name"),
    ({"safety": "robust"}, "safety must be 'paper' or 'sampled', got 'robust'"),
    ({"speed": "disc", "backend": "osqp"}, "backend 'osqp' solves QPs only; speed='disc'"),
    ({"speed": "box"}, "speed must be 'polygon' or 'disc'"),
    ({"sides": 3}, "sides must be an integer >= 4"),
    ({"gamma": 1.5}, "gamma"),
    ({"on_infeasible": "ignore"}, "on_infeasible"),
    ({"gain": -1.0}, "gain"),
    ({"give": 0.1}, "give applies to QPSafetyFilter only"),
    ({"margin": 0.05, "backend": "cvxpy"}, "margin applies to QPSafetyFilter only"),
])
def test_bad_input_is_named(kw, match):
    with pytest.raises(qf.QPFormationError, match=match):
        qf.CentralisedQP(**kw)


def test_bad_input_from_the_scenario_and_the_registry():
    with pytest.raises(qf.QPFormationError, match="speed_limit"):
        qf.controllers.make_controller("qp-central", speed_limit=1)
    sc = qf.scenarios.paper_line(robot=qf.Unicycle(max_speed=0.2))
    with pytest.raises(qf.InvalidInputError, match="point robots only, not robot 'R1' "
                                                   r"\(Unicycle\)"):
        qf.simulate(sc, qf.CentralisedQP(safety="sampled"))
    with pytest.raises(qf.InvalidInputError, match="unknown team QP backend"):
        make_team_solver("mosek", sc.network, 16, "polygon")


def test_missing_package_gives_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "clarabel", None)
    with pytest.raises(qf.errors.BackendNotAvailable, match="pip install clarabel"):
        qf.CentralisedQP(backend="clarabel")


def test_build_central_rows_are_the_sum_of_the_per_robot_rows():
    """The sampled joint row's bound is the sum of the per-robot filter's two bounds."""
    sc, views = _states(3)[2]
    net = sc.network
    terms = team_terms(net, views, 1.0)
    pr = build_central(net, terms, "sampled", sc.dt)
    L, v, dt = net.curvature, net.max_speed, sc.dt
    T = np.minimum(0.0, 0.5 * pr.g) - 1e-10
    single = (T - pr.g) / (2 * dt) - L * dt * v * v
    ok = pr.g <= 0
    np.testing.assert_allclose(pr.b[ok], 2 * single[ok], rtol=1e-12)


def _sampled_states(count):
    """Jittered trees whose constraints all hold (g <= 0) and that have sampled rows."""
    out = []
    for seed in range(400):
        sc = _tree(4 + seed % 22, seed, 0.35)
        q = sc.initial_positions()
        if (sc.network.constraint_values(q) > 0).any():
            continue
        c = qf.CentralisedQP(safety="sampled")
        c.reset(sc.network, sc.dt)
        views = perfect_views(sc.network, q)
        if c.problem(sc.network, views).in_qp.any():
            out.append((sc, views))
        if len(out) == count:
            break
    return out


def _sat(u, v):
    speed = np.linalg.norm(u, axis=1)
    return u * np.minimum(1.0, v / np.maximum(speed, 1e-300))[:, None]


def test_fault_tolerant_one_step_under_any_stop_or_slowdown():
    """With each constraint's one-robot rows, any factors in [0, 1] keep g <= 0."""
    rng = np.random.default_rng(7)
    cases = 0
    for sc, views in _sampled_states(15):
        net = sc.network
        c = qf.CentralisedQP(safety="sampled", fault_tolerant=True)
        c.reset(net, sc.dt)
        u = _sat(c.compute(net, views).u, net.max_speed)
        sigmas = [rng.choice([0.0, 1.0, rng.uniform()], size=net.n) for _ in range(20)]
        sigmas += [np.where(np.arange(net.n) == i, 0.0, 1.0) for i in range(net.n)]
        for sigma in sigmas:
            g1 = net.constraint_values(views.own + sc.dt * sigma[:, None] * u)
            assert g1.max() <= 0.0
            cases += 1
    assert cases >= 300


def test_a_stopped_robot_breaks_the_plain_joint_plan_but_not_the_fault_tolerant_one():
    """On the states of the paper's line under the plain central plan, with R3 stopped:
    one step of the plain plan breaks R3's constraint at some state (measured), one
    step of the fault-tolerant plan never does."""
    sc = qf.scenarios.paper_line()
    net = sc.network
    res = qf.simulate(sc, qf.CentralisedQP(safety="sampled"))
    sigma = np.array([1.0, 1.0, 0.0])
    ctrls = {ft: qf.CentralisedQP(safety="sampled", fault_tolerant=ft) for ft in (False, True)}
    for c in ctrls.values():
        c.reset(net, sc.dt)
    broken = {False: 0, True: 0}
    checked = 0
    for k in range(0, len(res.t) - 1, 5):
        q = res.positions[k]
        if (net.constraint_values(q) > 0).any():
            continue
        checked += 1
        for ft, c in ctrls.items():
            u = _sat(c.compute(net, perfect_views(net, q, float(res.t[k]))).u, net.max_speed)
            broken[ft] += int(net.constraint_values(q + sc.dt * sigma[:, None] * u).max() > 0)
    assert checked > 100
    assert broken[False] > 0
    assert broken[True] == 0


def test_fault_tolerant_keeps_the_papers_line_and_matches_clarabel():
    sc = qf.scenarios.paper_line()
    res = qf.simulate(sc, qf.CentralisedQP(safety="sampled", fault_tolerant=True))
    rep = check_sampled(res)
    assert rep.max_g <= 0 and rep.filtered > 0
    for sc, views in _sampled_states(6):
        net = sc.network
        sol = []
        for be in ("osqp", "clarabel"):
            c = qf.CentralisedQP(safety="sampled", fault_tolerant=True, backend=be)
            c.reset(net, sc.dt)
            pr = c.problem(net, views)
            sol.append(solve_central(pr, c._solver, "relax", net))
        assert sol[0].solved.violation(sol[0].u) <= 1e-9
        np.testing.assert_allclose(sol[0].u, sol[1].u, atol=1e-4)
        assert sol[0].solved.objective(sol[0].u) <= sol[1].solved.objective(sol[1].u) + 1e-10


def test_fault_tolerant_needs_the_sampled_condition():
    with pytest.raises(qf.InvalidInputError, match="fault_tolerant applies to safety='sampled'"):
        qf.CentralisedQP(fault_tolerant=True)
    with pytest.raises(qf.errors.InvalidTypeError, match="fault_tolerant must be a bool"):
        qf.CentralisedQP(safety="sampled", fault_tolerant="yes")


def test_bench_rows_of_the_team_qp():
    from qpformation.bench.qp import bench_rows

    rows = bench_rows(sizes=(), repeats=1, min_time=1e-4, central_sizes=(3, 30))
    names = [(r["size"], r["row"]) for r in rows]
    assert names == [(3.0, "qp-central paper team step"), (3.0, "qp-central sampled team step"),
                     (30.0, "qp-central paper team step"), (30.0, "qp-central sampled team step")]
    for r in rows:
        assert r["qp_robots"] > 0 and r["ratio"] > 0 and "Robotarium" in r["note"]
