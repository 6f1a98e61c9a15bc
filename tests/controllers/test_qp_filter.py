"""The QP safety filter as a controller: equivalences with the closed-form law, policies."""

from __future__ import annotations

import numpy as np
import pytest
from support.qp_problems import BACKENDS, installed

import qpformation as qf
from qpformation.controllers import control_step, make_controller, perfect_views
from qpformation.model.potentials import gradients
from qpformation.qp import QPStatus

QP_SKIPPED, QP_OPTIMAL = QPStatus.SKIPPED, QPStatus.OPTIMAL
QP_RELAXED_POSITIVITY, QP_RELAXED_RATES = QPStatus.RELAXED_POSITIVITY, QPStatus.RELAXED_RATES
QP_STOPPED = QPStatus.STOPPED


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
    assert prob.labels == ("R2->R1", "positivity")
    assert prob.mode == qf.Mode.CRITICAL
    assert prob.build_time > 0
    res = qf.qp.solve(prob)
    assert res.build_time == prob.build_time and res.solve_time > 0
    np.testing.assert_allclose(prob.A[0], [0.0, 2.8])              # ∂g/∂q_R1 = 2 d
    # b = −∂g/∂q_source · v̂_source = −(−2d)·(0, −0.1) = −0.28
    np.testing.assert_allclose(prob.b[0], -0.28)
    np.testing.assert_allclose(prob.A[1], [0.0, -1.0])             # ∇φ/‖∇φ‖, ∇φ = q − goal
    np.testing.assert_allclose(prob.u_nom, [0.0, 6.0])             # eq. 3, k = 1
    np.testing.assert_allclose(prob.b[1], 0.0)
    static = qf.qp.build(net, views, 0)
    assert static.labels == ("R2->R1", "positivity") and static.b[0] == 0.0
    safe = qf.qp.build(net, views, "R2")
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
    with pytest.warns(qf.errors.UnsafeStartWarning):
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
        prob = qf.qp.build(net, views, robot)
        res = qf.qp.solve(prob, backend, on_infeasible="none")
        np.testing.assert_allclose(res.x, prob.u_nom, rtol=0, atol=1e-9)
    out = control_step(sc, qf.QPSafetyFilter(backend=backend), q)
    ref = control_step(sc, qf.ClosedFormSwitching(), q)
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
    qp = qf.QPSafetyFilter(gain=k, backend=backend)
    cf = qf.ClosedFormSwitching(gain=k, alpha="minimal")
    checked = binding = 0
    for q in configs:
        out = control_step(sc, qp, q)
        ref = control_step(sc, cf, q)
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
        out = control_step(sc, ctrl, q)
        g, _, gt = net.evaluate(q[net.source], q[net.target])
        act = out.active
        seen_multi |= bool((np.bincount(net.target[act], minlength=net.n) >= 2).any())
        ġ = np.einsum("ij,ij->i", gt, out.u[net.target])
        assert (ġ[act & (g < 0)] <= 1e-8).all()                       # ġ ≤ 0 (static)
        assert (ġ[act & (g >= 0)] <= -g[act & (g >= 0)] + 1e-8).all()  # recovery, κ = 1
        gphi = gradients(q, q[net.leader], net.offset, net.goal, net.is_lead)
        crit = out.modes == qf.Mode.CRITICAL
        assert (np.einsum("ij,ij->i", gphi, out.u)[crit] <= 1e-8).all()   # eq. 6: φ̇ ≤ 0
        assert (out.info["status"] == np.where(out.modes > 0, QP_OPTIMAL, QP_SKIPPED)).all()
    assert seen_multi


# -- decentralisation ------------------------------------------------------------------
@pytest.mark.parametrize("backend", ["exact", backend_param("qpsolvers")])
def test_moving_a_robot_outside_the_view_changes_nothing(backend):
    sc = qf.scenarios.random_tree(25, seed=5, both_directions=True)
    net = sc.network
    rng = np.random.default_rng(5)
    q = sc.initial_positions() + rng.uniform(-0.4, 0.4, size=(net.n, 2))
    base = control_step(sc, qf.QPSafetyFilter(backend=backend), q)
    assert (base.modes == qf.Mode.CRITICAL).sum() >= 3
    for j in range(net.n):
        moved = q.copy()
        moved[j] += rng.uniform(-0.5, 0.5, size=2)
        out = control_step(sc, qf.QPSafetyFilter(backend=backend), moved)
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
    out = control_step(sc, qf.QPSafetyFilter(backend=backend, neighbour_motion="estimate",
                                                on_infeasible="raise"), q, velocities=vel)
    assert out.info["status"][0] == QP_RELAXED_POSITIVITY and out.info["relaxed"][0]
    np.testing.assert_allclose(out.u[0], [0.0, -0.1], atol=1e-7)


def _squeezed(**kw):
    """R2 keeps both R1 (above it) and R3 (below it) in range, 1.4 m each side."""
    f = qf.FormationGraph(lead="R1", goal=(0.0, 6.0),
                          edges=[("R1", "R2", (0.0, -1.0)), ("R2", "R3", (0.0, -1.0))])
    c = qf.ConstraintGraph([qf.RangeConstraint("R1", "R2", 1.6, 1.3),
                            qf.RangeConstraint("R3", "R2", 1.6, 1.3)])
    init = kw.pop("initial", {"R1": (0.0, 1.4), "R2": (0.0, 0.0), "R3": (0.0, -1.4)})
    return qf.Scenario(formation=f, constraints=c, initial=init, **kw)


@pytest.mark.parametrize("backend", ALL)
def test_neighbour_motion_no_command_can_match(backend):
    # R1 moves up and R3 down at 1 m/s: R2 would need u_y ≥ 1 and u_y ≤ −1
    sc = _squeezed()
    q = sc.initial_positions()
    vel = np.array([[0.0, 1.0], [0.0, 0.0], [0.0, -1.0]])

    def step(policy):
        ctrl = qf.QPSafetyFilter(backend=backend, neighbour_motion="estimate",
                                 on_infeasible=policy)
        return control_step(sc, ctrl, q, velocities=vel)

    relaxed = step("relax")
    assert relaxed.info["status"][1] == QP_RELAXED_RATES and relaxed.info["relaxed"][1]
    np.testing.assert_allclose(relaxed.u[1], [0.0, 0.0], atol=1e-7)   # static ġ ≤ 0 kept
    with pytest.raises(qf.InfeasibleQP, match="robot 'R2'.*R1->R2.*R3->R2") as err:
        step("raise")
    assert err.value.robot == "R2" and set(err.value.rows) == {"R1->R2", "R3->R2"}
    stopped = step("stop")
    assert stopped.info["status"][1] == QP_STOPPED and stopped.info["stopped"][1]
    np.testing.assert_array_equal(stopped.u[1], [0.0, 0.0])
    assert not stopped.info["stopped"][0]


@pytest.mark.parametrize("backend", ALL)
def test_two_recovery_rates_that_pull_apart(backend):
    # R2 is out of range of both R1 and R3, on opposite sides: the two recovery rows
    # ask for motion both ways, so only their static parts can be kept
    with pytest.warns(qf.errors.UnsafeStartWarning):
        sc = _squeezed(initial={"R1": (0.0, 1.7), "R2": (0.0, 0.0), "R3": (0.0, -1.7)})
    q = sc.initial_positions()

    def step(policy):
        return control_step(sc, qf.QPSafetyFilter(backend=backend, on_infeasible=policy), q)

    out = step("relax")
    assert out.modes[1] == qf.Mode.UNSAFE
    assert out.info["status"][1] == QP_RELAXED_RATES
    np.testing.assert_allclose(out.u[1], [0.0, 0.0], atol=1e-7)   # ġ ≤ 0 kept, rates dropped
    with pytest.raises(qf.InfeasibleQP, match="R1->R2"):
        step("raise")
    assert step("stop").info["stopped"][1]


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
    with pytest.raises(qf.errors.InvalidTypeError, match="gain"):
        qf.QPSafetyFilter(gain="fast")
    with pytest.raises(qf.InvalidInputError, match="on_infeasible"):
        qf.QPSafetyFilter(on_infeasible="ignore")
    with pytest.raises(qf.InvalidInputError, match="unknown QP backend"):
        qf.QPSafetyFilter(backend="gurobi-direct")
    with pytest.raises(qf.InvalidInputError, match="recovery_rate"):
        qf.QPSafetyFilter(recovery_rate=-1.0)
    with pytest.raises(qf.InvalidInputError, match=r"takes no options, got \[.box.\]"):
        qf.QPSafetyFilter(box=True)
    with pytest.raises(qf.InvalidInputError, match="safety"):
        qf.QPSafetyFilter(safety="robust")
    for gamma in (0.0, -0.5, 1.5):
        with pytest.raises(qf.InvalidInputError, match="gamma"):
            qf.QPSafetyFilter(safety="sampled", gamma=gamma)
    with pytest.raises(qf.InvalidInputError, match="margin"):
        qf.QPSafetyFilter(safety="sampled", margin=-0.01)
    with pytest.raises(qf.InvalidInputError, match="margin"):
        qf.QPSafetyFilter(safety="paper", margin=0.01)
    with pytest.raises(qf.InvalidInputError, match="neighbour_motion"):
        qf.QPSafetyFilter(safety="sampled", neighbour_motion="estimate")
    with pytest.raises(qf.errors.InvalidTypeError, match="feedforward"):
        qf.QPSafetyFilter(feedforward="yes")
    assert isinstance(qf.QPFormationError, type)


@pytest.mark.skipif(not installed("osqp"), reason="osqp is not installed")
def test_reset_is_idempotent_for_the_same_network():
    sc, q = _critical_pair()
    ctrl = qf.QPSafetyFilter(backend="osqp")
    ctrl.reset(sc.network, sc.dt)
    be = ctrl._backend
    control_step(sc, ctrl, q)
    assert ctrl._backend is be and len(be._solvers) == 1
    other = line()
    ctrl.reset(other.network, other.dt)
    assert ctrl._backend is not be
    assert isinstance(ctrl, qf.controllers.Controller)
    assert "backend='osqp'" in repr(ctrl)


def test_large_batches_split_by_width_give_the_same_optima():
    import warnings

    from qpformation.laws import team_terms
    from qpformation.qp import exact
    from qpformation.qp.options import FilterOptions
    from qpformation.qp.rows import assemble

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.errors.UnsafeStartWarning)
        sc = qf.scenarios.random_tree(5000, seed=2, jitter=0.35)
    net = sc.network
    opts = FilterOptions()
    views = perfect_views(net, sc.initial_positions())
    batch = assemble(net, team_terms(net, views, opts.gain), opts, views)
    counts = (batch.kinds[:, :-1] >= 0).sum(axis=1)
    assert batch.size >= exact.SPLIT_MIN and batch.h.shape[1] > 2 and (counts <= 1).any()
    x1, z1, f1 = exact.solve_many(None, batch.u_nom, batch.gx, batch.gy, batch.h, counts)
    x2, z2, f2 = exact.project_xy(batch.u_nom, np.ascontiguousarray(batch.gx),
                                  np.ascontiguousarray(batch.gy), batch.h)
    np.testing.assert_array_equal(f1, f2)
    np.testing.assert_allclose(x1[f1], x2[f2], rtol=0, atol=1e-12)
    np.testing.assert_allclose(z1[f1], z2[f2], rtol=0, atol=1e-9)


class _OneByOne:
    """The exact backend without its vectorised path: one pure-Python solve per robot."""

    name = "exact-one-by-one"

    def __init__(self):
        from qpformation.qp.exact import ExactBackend
        self._be = ExactBackend()

    def solve(self, P, q, A, b, key=None):
        return self._be.solve(P, q, A, b, key)


@pytest.mark.parametrize("safety", ["paper", "sampled"])
@pytest.mark.parametrize("n,jitter", [(12, 0.6), (200, 0.3), (1500, 0.3)])
def test_exact_fast_path_gives_the_general_paths_answer(n, jitter, safety):
    """The exact backend's vectorised step against the same rows solved robot by robot."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.errors.UnsafeStartWarning)
        sc = qf.scenarios.random_tree(n, seed=n, jitter=jitter)
    net = sc.network
    views = perfect_views(net, sc.initial_positions())
    fast = qf.QPSafetyFilter(backend="exact", safety=safety)
    fast.reset(net, sc.dt)
    a = fast.compute(net, views)
    assert (a.info["status"] == 1).sum() > 0
    slow = qf.QPSafetyFilter(backend="exact", safety=safety)
    slow.reset(net, sc.dt)
    slow._backend = _OneByOne()
    b = slow.compute(net, views)
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(a.modes, b.modes)
    np.testing.assert_allclose(a.alpha, b.alpha, rtol=0, atol=1e-9)
    for key in ("status", "rows", "relaxed", "stopped"):
        np.testing.assert_array_equal(a.info[key], b.info[key])
