"""The QP safety filter as a controller: equivalences with the closed-form law, policies."""

from __future__ import annotations

import numpy as np
import pytest
from qp_problems import BACKENDS, installed

import qpformation as qf
from qpformation.controllers import make_controller, perfect_views
from qpformation.controllers.qp_filter import (
    QP_OPTIMAL,
    QP_RELAXED_POSITIVITY,
    QP_RELAXED_RATES,
    QP_SKIPPED,
    QP_STOPPED,
)
from qpformation.potentials import gradients


def backend_param(name):
    return pytest.param(name, marks=pytest.mark.skipif(
        not installed(name), reason=f"QP backend {name!r} is not installed"), id=name)


ALL = [backend_param(b) for b in BACKENDS]


def line(**kw):
    kw.setdefault("stop_robot", None)
    return qf.scenarios.paper_line(n=2, **kw)


# -- the build -------------------------------------------------------------------------
def test_build_rows_of_a_critical_robot():
    sc = line()
    net = sc.network
    q = np.array([[0.0, 0.0], [0.0, -1.4]])          # R1 keeps R2: 1.4 m > 1.3 m
    views = perfect_views(net, q, velocities=np.array([[0.0, 0.0], [0.0, -0.1]]))
    prob = qf.qp.build(net, views, "R1", neighbour_motion="estimate")
    assert prob.labels == ("R2->R1", "positivity", "box:+x", "box:-x", "box:+y", "box:-y")
    assert prob.mode == qf.Mode.CRITICAL
    assert prob.build_time > 0
    res = qf.qp.solve(prob)
    assert res.build_time == prob.build_time and res.solve_time > 0
    np.testing.assert_allclose(prob.A[0], [0.0, 2.8])              # ∂g/∂q_R1 = 2 d
    # b = −∂g/∂q_source · v̂_source = −(−2d)·(0, −0.1) = −0.28
    np.testing.assert_allclose(prob.b[0], -0.28)
    np.testing.assert_allclose(prob.A[1], [0.0, -1.0])             # ∇φ/‖∇φ‖, ∇φ = q − goal
    np.testing.assert_allclose(prob.u_nom, [0.0, 6.0])             # eq. 3, k = 1
    np.testing.assert_allclose(prob.b[2:], 0.2)
    static = qf.qp.build(net, views, 0, box=False)
    assert static.labels == ("R2->R1", "positivity") and static.b[0] == 0.0
    safe = qf.qp.build(net, views, "R2", box=False)
    assert safe.rows == 0 and safe.mode == qf.Mode.SAFE
    with pytest.raises(qf.InvalidInputError, match="unknown robot 'R9'"):
        qf.qp.build(net, views, "R9")
    with pytest.raises(qf.InvalidInputError, match="neighbour_motion"):
        qf.qp.build(net, views, "R1", neighbour_motion="guess")
    with pytest.raises(qf.InvalidInputError, match="nope"):
        qf.qp.build(net, views, "R1", nope=1)


def test_recovery_rate_row_of_an_unsafe_robot():
    sc = line()
    q = np.array([[0.0, 0.0], [0.0, -1.7]])
    with pytest.warns(qf.UnsafeStartWarning):
        sc = sc.replace(initial={"R1": (0.0, 0.0), "R2": (0.0, -1.7)})
    prob = qf.qp.build(sc.network, perfect_views(sc.network, q), "R1", recovery_rate=2.0)
    assert prob.mode == qf.Mode.UNSAFE
    assert "positivity" not in prob.labels                          # eq. 4 ignores φ
    np.testing.assert_allclose(prob.b[0], -2.0 * (1.7**2 - 1.6**2))  # b = −κ g


# -- equivalences with the closed-form law ---------------------------------------------
@pytest.mark.parametrize("backend", ALL)
def test_no_binding_row_gives_the_safe_law(backend):
    # the lead's goal lies behind it: its active row does not bind, and a SAFE robot
    # (no rows) gets its nominal: both are the SAFE law, eq. 3
    sc = line(goal=(0.0, -6.0))
    net = sc.network
    q = np.array([[0.0, 0.0], [0.0, -1.4]])
    views = perfect_views(net, q)
    for robot in ("R1", "R2"):
        prob = qf.qp.build(net, views, robot, box=False)
        res = qf.qp.solve(prob, backend, on_infeasible="none")
        np.testing.assert_allclose(res.x, prob.u_nom, rtol=0, atol=1e-9)
    out = qf.control_step(sc, qf.QPSafetyFilter(backend=backend, box=False), q)
    ref = qf.control_step(sc, qf.ClosedFormSwitching(), q)
    assert out.modes.tolist() == [qf.Mode.CRITICAL, qf.Mode.SAFE]
    np.testing.assert_allclose(out.u, -gradients(q, q[net.leader], net.offset, net.goal,
                                                  net.is_lead), rtol=0, atol=1e-9)
    np.testing.assert_allclose(out.u[1], ref.u[1], rtol=0, atol=1e-9)
    assert out.info["status"].tolist() == [QP_OPTIMAL, QP_SKIPPED]


def _random_configs(count, n=20, seed=0):
    sc = qf.scenarios.random_tree(n, seed=seed)
    rng = np.random.default_rng(seed)
    q0 = sc.initial_positions()
    return sc, [q0 + rng.uniform(-0.45, 0.45, size=q0.shape) for _ in range(count)]


@pytest.mark.parametrize("backend", ALL)
def test_one_active_row_is_the_critical_law_with_minimal_alpha(backend):
    """u* = u_nom − λ∇g (eq. 5 with α* = λ/k), α* obeys eq. 6, = closed-form 'minimal'."""
    k = 1.7
    sc, configs = _random_configs(40)
    net = sc.network
    qp = qf.QPSafetyFilter(gain=k, backend=backend, box=False)
    cf = qf.ClosedFormSwitching(gain=k, alpha="minimal")
    checked = binding = 0
    for q in configs:
        out = qf.control_step(sc, qp, q)
        ref = qf.control_step(sc, cf, q)
        nact = np.bincount(net.target[out.active], minlength=net.n)
        one = (out.modes == qf.Mode.CRITICAL) & (nact == 1)
        checked += int(one.sum())
        binding += int((one & (out.alpha > 1e-9)).sum())
        np.testing.assert_allclose(out.u[one], ref.u[one], rtol=0, atol=1e-8)
        np.testing.assert_allclose(out.alpha[one], ref.alpha[one], rtol=0, atol=1e-8)
        gphi = gradients(q, q[net.leader], net.offset, net.goal, net.is_lead)
        g, _, gt = net.evaluate(q[net.source], q[net.target])
        for i in np.flatnonzero(one):
            e = int(np.flatnonzero(out.active & (net.target == i))[0])
            a = out.alpha[i]
            assert a >= -1e-12
            np.testing.assert_allclose(out.u[i], -k * (a * gt[e] + gphi[i]), atol=1e-8)  # eq. 5
            dot = gphi[i] @ gt[e]
            if dot < 0 and a > 0:
                assert a < gphi[i] @ gphi[i] / abs(dot) + 1e-12                        # eq. 6
        # safe robots: the SAFE law
        safe = out.modes == qf.Mode.SAFE
        np.testing.assert_allclose(out.u[safe], ref.u[safe], rtol=0, atol=1e-12)
        assert np.isnan(out.alpha[~(out.modes == qf.Mode.CRITICAL)]).all()
    assert checked >= 50 and binding >= 20


@pytest.mark.parametrize("backend", ALL)
def test_every_row_holds_with_many_active_rows(backend):
    sc = qf.scenarios.random_tree(20, seed=3, both_directions=True)
    net = sc.network
    rng = np.random.default_rng(3)
    q0 = sc.initial_positions()
    ctrl = qf.QPSafetyFilter(backend=backend)
    seen_multi = False
    for _ in range(10):
        q = q0 + rng.uniform(-0.45, 0.45, size=q0.shape)
        out = qf.control_step(sc, ctrl, q)
        g, _, gt = net.evaluate(q[net.source], q[net.target])
        act = out.active
        seen_multi |= bool((np.bincount(net.target[act], minlength=net.n) >= 2).any())
        ġ = np.einsum("ij,ij->i", gt, out.u[net.target])
        assert (ġ[act & (g < 0)] <= 1e-8).all()                       # ġ ≤ 0 (static)
        assert (ġ[act & (g >= 0)] <= -g[act & (g >= 0)] + 1e-8).all()  # recovery, κ = 1
        gphi = gradients(q, q[net.leader], net.offset, net.goal, net.is_lead)
        crit = out.modes == qf.Mode.CRITICAL
        assert (np.einsum("ij,ij->i", gphi, out.u)[crit] <= 1e-8).all()   # eq. 6: φ̇ ≤ 0
        assert (np.abs(out.u) <= net.max_speed + 1e-9).all()
        assert (out.info["status"] == np.where(out.modes > 0, QP_OPTIMAL, QP_SKIPPED)).all()
    assert seen_multi


# -- decentralisation ------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["exact", backend_param("qpsolvers")])
def test_moving_a_robot_outside_the_view_changes_nothing(backend):
    sc = qf.scenarios.random_tree(25, seed=5, both_directions=True)
    net = sc.network
    rng = np.random.default_rng(5)
    q = sc.initial_positions() + rng.uniform(-0.4, 0.4, size=(net.n, 2))
    base = qf.control_step(sc, qf.QPSafetyFilter(backend=backend), q)
    assert (base.modes == qf.Mode.CRITICAL).sum() >= 3
    for j in range(net.n):
        moved = q.copy()
        moved[j] += rng.uniform(-0.5, 0.5, size=2)
        out = qf.control_step(sc, qf.QPSafetyFilter(backend=backend), moved)
        sees = (net.leader == j) | (np.arange(net.n) == j)
        sees[net.target[net.source == j]] = True
        same = ~sees
        np.testing.assert_array_equal(out.u[same], base.u[same])
        np.testing.assert_array_equal(out.alpha[same], base.alpha[same])


# -- infeasibility ---------------------------------------------------------------------
def _critical_pair(**kw):
    sc = line(**kw)
    q = np.array([[0.0, 0.0], [0.0, -1.4]])
    return sc, q


@pytest.mark.parametrize("backend", ALL)
def test_positivity_row_is_relaxed_first_and_reported(backend):
    # R2 backs away at 0.1 m/s: R1 must back off too (u_y ≤ −0.1), against φ̇ ≤ 0
    sc, q = _critical_pair()
    vel = np.array([[0.0, 0.0], [0.0, -0.1]])
    out = qf.control_step(sc, qf.QPSafetyFilter(backend=backend, neighbour_motion="estimate",
                                                on_infeasible="raise"), q, velocities=vel)
    assert out.info["status"][0] == QP_RELAXED_POSITIVITY and out.info["relaxed"][0]
    np.testing.assert_allclose(out.u[0], [0.0, -0.1], atol=1e-7)


@pytest.mark.parametrize("backend", ALL)
def test_neighbour_motion_no_command_can_match(backend):
    # R2 backs away at 1 m/s; R1 would need u_y ≤ −1 with a 0.2 m/s box
    sc, q = _critical_pair()
    vel = np.array([[0.0, 0.0], [0.0, -1.0]])

    def step(policy):
        ctrl = qf.QPSafetyFilter(backend=backend, neighbour_motion="estimate",
                                 on_infeasible=policy)
        return qf.control_step(sc, ctrl, q, velocities=vel)

    relaxed = step("relax")
    assert relaxed.info["status"][0] == QP_RELAXED_RATES and relaxed.info["relaxed"][0]
    np.testing.assert_allclose(relaxed.u[0], [0.0, 0.0], atol=1e-7)   # static ġ ≤ 0 kept
    with pytest.raises(qf.InfeasibleQP, match="robot 'R1'.*R2->R1") as err:
        step("raise")
    assert err.value.robot == "R1" and "R2->R1" in err.value.rows
    stopped = step("stop")
    assert stopped.info["status"][0] == QP_STOPPED and stopped.info["stopped"][0]
    np.testing.assert_array_equal(stopped.u[0], [0.0, 0.0])
    assert not stopped.info["stopped"][1]


@pytest.mark.parametrize("backend", ALL)
def test_box_too_small_for_the_recovery_rate(backend):
    with pytest.warns(qf.UnsafeStartWarning):
        sc = line(max_speed=0.01).replace(initial={"R1": (0.0, 0.0), "R2": (0.0, -1.7)})
    q = sc.initial_positions()

    def step(policy):
        return qf.control_step(sc, qf.QPSafetyFilter(backend=backend, on_infeasible=policy), q)

    out = step("relax")
    assert out.modes[0] == qf.Mode.UNSAFE
    assert out.info["status"][0] == QP_RELAXED_RATES
    np.testing.assert_allclose(out.u[0], [0.0, 0.0], atol=1e-7)   # ġ ≤ 0 kept, rate dropped
    with pytest.raises(qf.InfeasibleQP, match="box:"):
        step("raise")
    assert step("stop").info["stopped"][0]


def test_simulation_keeps_the_info():
    sc, q = _critical_pair(duration=1.0)
    res = qf.simulate(sc, qf.QPSafetyFilter())
    T = len(res.t)
    for key in ("status", "relaxed", "stopped", "rows", "solve_time"):
        assert res.info[key].shape == (T, 2)
    assert res.info["relaxed"].dtype == bool
    assert (res.info["solve_time"] >= 0).all()
    frame = res.to_frame()
    assert "status" in frame.columns


# -- the controller object -------------------------------------------------------------
def test_registry_names():
    assert make_controller("qp-exact").name == "qp-exact"
    assert make_controller("qp-exact", gain=2.0).gain == 2.0
    if installed("osqp"):
        assert make_controller("qp-osqp").backend == "osqp"
    if installed("cvxpy"):
        c = make_controller("qp-cvxpy")
        assert c.backend == "cvxpy" and c.solver is None
        assert make_controller("qp-cvxpy:OSQP").solver == "OSQP"
    if installed("qpsolvers"):
        c = make_controller("qp-qpsolvers:daqp")
        assert c.backend == "qpsolvers" and c.solver == "daqp" and c.name == "qp-qpsolvers:daqp"
        with pytest.raises(qf.InvalidInputError, match="needs a solver"):
            make_controller("qp-qpsolvers")
        with pytest.raises(qf.InvalidInputError, match="refused"):
            make_controller("qp-qpsolvers:proxqp")
    with pytest.raises(qf.InvalidInputError, match="takes no"):
        make_controller("qp-exact:daqp")


def test_bad_parameters_name_the_field():
    with pytest.raises(qf.InvalidInputError, match="gain"):
        qf.QPSafetyFilter(gain=-1.0)
    with pytest.raises(qf.InvalidTypeError, match="gain"):
        qf.QPSafetyFilter(gain="fast")
    with pytest.raises(qf.InvalidInputError, match="on_infeasible"):
        qf.QPSafetyFilter(on_infeasible="ignore")
    with pytest.raises(qf.InvalidInputError, match="unknown QP backend"):
        qf.QPSafetyFilter(backend="gurobi-direct")
    with pytest.raises(qf.InvalidInputError, match="recovery_rate"):
        qf.QPSafetyFilter(recovery_rate=-1.0)
    with pytest.raises(qf.InvalidTypeError, match="box"):
        qf.QPSafetyFilter(box="yes")


@pytest.mark.skipif(not installed("osqp"), reason="osqp is not installed")
def test_reset_is_idempotent_for_the_same_network():
    sc, q = _critical_pair()
    ctrl = qf.QPSafetyFilter(backend="osqp")
    ctrl.reset(sc.network, sc.dt)
    be = ctrl._backend
    qf.control_step(sc, ctrl, q)
    assert ctrl._backend is be and len(be._solvers) == 1
    other = line()
    ctrl.reset(other.network, other.dt)
    assert ctrl._backend is not be
    assert isinstance(ctrl, qf.Controller)
    assert "backend='osqp'" in repr(ctrl)


def test_large_batches_split_by_width_give_the_same_optima():
    import warnings

    from qpformation.controllers.qp_filter import _SPLIT_MIN, _solve_split
    from qpformation.qp.exact import solve_batch_box
    from qpformation.qp.problem import FilterOptions, assemble, team_terms

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.UnsafeStartWarning)
        sc = qf.scenarios.random_tree(5000, seed=2, jitter=0.35)
    net = sc.network
    opts = FilterOptions()
    terms = team_terms(net, perfect_views(net, sc.initial_positions()), opts)
    batch = assemble(net, terms, opts, np.flatnonzero(terms.modes))
    assert batch.size >= _SPLIT_MIN and batch.b.shape[1] > 2
    x1, z1, f1 = _solve_split(batch, net.max_speed)
    x2, z2, f2 = solve_batch_box(batch.u_nom, batch.A, batch.b, net.max_speed)
    np.testing.assert_array_equal(f1, f2)
    np.testing.assert_allclose(x1[f1], x2[f2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(z1[f1], z2[f2], rtol=0, atol=1e-9)


@pytest.mark.parametrize("n,jitter", [(12, 0.6), (200, 0.3), (1500, 0.3)])
def test_exact_fast_path_gives_the_general_paths_answer(monkeypatch, n, jitter):
    """The fused one-pass step of the exact backend against assemble + batch solve."""
    import warnings

    from qpformation.controllers.base import perfect_views
    from qpformation.controllers.qp_filter import QPSafetyFilter

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.UnsafeStartWarning)
        sc = qf.scenarios.random_tree(n, seed=n, jitter=jitter)
    net = sc.network
    views = perfect_views(net, sc.initial_positions())
    fast = QPSafetyFilter(backend="exact")
    fast.reset(net, sc.dt)
    taken = []
    fused = QPSafetyFilter._fused_exact
    monkeypatch.setattr(QPSafetyFilter, "_fused_exact",
                        lambda self, *args: taken.append(fused(self, *args)) or taken[-1])
    a = fast.compute(net, views)
    assert taken == [True] and (a.info["status"] == 1).sum() > 0
    monkeypatch.setattr(QPSafetyFilter, "_fused_exact", lambda self, *args: False)
    slow = QPSafetyFilter(backend="exact")
    slow.reset(net, sc.dt)
    b = slow.compute(net, views)
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(a.modes, b.modes)
    np.testing.assert_allclose(a.alpha, b.alpha, rtol=0, atol=1e-12)
    for key in ("status", "rows", "relaxed", "stopped"):
        np.testing.assert_array_equal(a.info[key], b.info[key])
