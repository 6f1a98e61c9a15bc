"""The sampled-time QP filter: its one-step guarantee, runs that keep it, and its limits.

The guarantee (``QPSafetyFilter`` Notes, ``docs/design.md``): single-integrator robots,
jointly convex constraints with a curvature bound; if every constraint has ``g ≤ 0``
at step ``k``, every one has ``g ≤ 0`` at step ``k+1``, whatever subset of robots is
stopped, slowed or failed, with exact views, or with view errors up to ``margin``.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from support.qp_problems import BACKENDS, installed
from support.teams import random_team

import qpformation as qf
from qpformation.controllers import Views, control_step, perfect_views
from qpformation.laws import team_terms
from qpformation.qp.options import FilterOptions
from qpformation.qp.rows import assemble
from qpformation.qp.sampled import sampled_scale

# the one-step cases draw γ down to 0.1 on purpose: the fixed-point warning is expected
pytestmark = pytest.mark.filterwarnings("ignore::qpformation.errors.SampledFixedPointWarning")


@st.composite
def _step_case(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 12))
    names, q, cons, offsets, goal, r = random_team(rng, n, ellipses=draw(st.booleans()))
    assume(cons)
    vmax = float(rng.uniform(0.05, 2.0))
    dt = float(rng.choice([0.01, 0.05, 0.2, 0.5]))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", qf.QPFormationWarning)
            sc = qf.Scenario(formation=qf.FormationGraph(lead="R0", goal=goal, edges=offsets),
                             constraints=qf.ConstraintGraph(cons),
                             initial={nm: tuple(p) for nm, p in zip(names, q)},
                             robot=qf.SingleIntegrator(vmax), duration=10.0, dt=dt)
    except qf.errors.ConditionOneError:
        assume(False)
    # speed factors of the faults: stopped (0), slowed, or free (1)
    factor = rng.choice([0.0, 1.0, -1.0], size=n)
    factor = np.where(factor < 0, rng.uniform(0, 1, size=n), factor)
    gain = float(rng.uniform(0.2, 5.0))
    gamma = float(rng.choice([1.0, 0.5, 0.1, rng.uniform(0.01, 1.0)]))
    return sc, factor, gain, gamma, rng


def _next_g(sc, u, factor, q):
    st_ = sc.robot.step(q.copy(), u, sc.dt, factor)
    return sc.network.constraint_values(st_.state[:, :2])


@settings(max_examples=400)
@given(_step_case())
def test_one_step_keeps_every_constraint_whatever_is_stopped_or_slowed(case):
    sc, factor, gain, gamma, _ = case
    q = sc.initial_positions()
    g0 = sc.network.constraint_values(q)
    assume((g0 <= 0).all())
    out = control_step(sc, qf.QPSafetyFilter(gain=gain, safety="sampled", gamma=gamma), q)
    g1 = _next_g(sc, out.u, factor, q)
    assert (g1 <= 0).all(), f"g(k+1) = {g1.max()} from g(k) = {g0[np.argmax(g1)]}"
    # with every robot free, the sampled condition g(k+1) ≤ (1 − γ)g(k) holds too
    g_free = _next_g(sc, out.u, np.ones(len(q)), q)
    assert (g_free <= np.minimum(0.0, (1 - gamma) * g0) + 1e-9).all()


@settings(max_examples=200)
@given(_step_case(), st.floats(0.001, 0.05))
def test_margin_covers_view_errors_up_to_it(case, eps):
    sc, factor, gain, gamma, rng = case
    net = sc.network
    assume(all(isinstance(c, qf.RangeConstraint) for c in net.constraints))
    assume((net.range_radius > 4 * eps).all())
    q = sc.initial_positions()
    assume((net.constraint_values(q) <= 0).all())

    def seen(rows):
        e = rng.normal(size=(len(rows), 2))
        e *= (eps * rng.uniform(0, 1, size=len(rows)) / np.linalg.norm(e, axis=1))[:, None]
        return q[rows] + e

    views = Views(0.0, q, seen(net.leader), seen(net.source), None, None, seen(net.target))
    ctrl = qf.QPSafetyFilter(gain=gain, safety="sampled", gamma=gamma, margin=eps)
    ctrl.reset(net, sc.dt)
    out = ctrl.compute(net, views)
    g1 = _next_g(sc, out.u, factor, q)
    assert (g1 <= 0).all()


def test_without_the_margin_view_errors_do_break_it():
    """The margin is needed: view errors without it break a constraint (R2 stopped)."""
    rng = np.random.default_rng(0)
    broken = 0
    for _ in range(300):
        sc = qf.scenarios.paper_line(n=2, stop_robot=None)
        net = sc.network
        q = np.array([[0.0, 0.0], [0.0, -1.5999]])
        e = 0.05 * rng.normal(size=(net.m, 2))
        views = Views(0.0, q, q[net.leader], q[net.source] + e, None, None, q[net.target] - e)
        ctrl = qf.QPSafetyFilter(safety="sampled")
        ctrl.reset(net, sc.dt)
        u = ctrl.compute(net, views).u
        broken += int((_next_g(sc, u, np.array([1.0, 0.0]), q) > 0).any())   # R2 stopped
    assert broken > 50


def test_scale_back_lands_on_the_exact_condition():
    rng = np.random.default_rng(4)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.QPFormationWarning)
        sc = qf.scenarios.random_tree(60, seed=4, spacing=1.55, jitter=0.05)
    net = sc.network
    views = perfect_views(net, sc.initial_positions())
    opts = FilterOptions(safety="sampled", gamma=0.5)
    batch = assemble(net, team_terms(net, views, 1.0), opts, views, sc.dt)
    assert batch.size > 5
    restored = 0
    for _ in range(20):
        x = rng.normal(size=(batch.size, 2)) * rng.uniform(0.01, 3.0)
        s = sampled_scale(batch, x)
        assert ((s >= 0) & (s <= 1)).all()
        xs = x * s[:, None]
        con = batch.kinds == qf.qp.RowKind.CONSTRAINT
        dt = sc.dt
        a = batch.gx * xs[:, :1] + batch.gy * xs[:, 1:]
        w = np.einsum("ij,ij->i", xs, xs)[:, None]
        G = batch.gval + 2 * dt * a + 4 * dt * dt * w           # range: exact
        moved = s > 0
        assert (G[con & moved[:, None]] <= batch.sampled.bound[con & moved[:, None]]
                + 1e-12).all()
        # where s = 0 no point of the ray in (0, 1] keeps every row: the robot stands still
        grid = np.linspace(1e-3, 1.0, 400)
        for j in np.flatnonzero(~moved):
            xs_j = grid[:, None] * x[j]
            aj = xs_j @ np.stack([batch.gx[j], batch.gy[j]])
            Gj = batch.gval[j] + 2 * dt * aj + 4 * dt * dt * (xs_j ** 2).sum(1)[:, None]
            ok_j = (Gj <= batch.sampled.bound[j]) | ~con[j]
            assert not ok_j.all(axis=1).any()
        stop_on_ok = (~moved) & ~(con & (batch.gval > batch.sampled.bound)).any(axis=1)
        assert not stop_on_ok.any() or (np.abs(x[stop_on_ok]).sum() == 0)
        # and nothing shorter than needed: where s < 1 some row is tight
        short = s < 1
        gap = np.where(con, batch.sampled.bound - G, np.inf).min(axis=1)
        assert (gap[short & (s > 0)] < 1e-9).all()
        restored += int((moved & (con & (batch.gval > batch.sampled.bound)).any(axis=1)).sum())
    assert restored > 0          # views that broke the condition and a ray that restores it


def _faulted_runs(count, seed, sizes=(4, 14), duration=40.0, **kw):
    rng = np.random.default_rng(seed)
    for i in range(count):
        n = int(rng.integers(sizes[0], sizes[1] + 1))
        yield qf.scenarios.random_faulted_tree(n, seed=seed + i, goal_distance=8.0,
                                               duration=duration, jitter=0.05, **kw)


def test_simulated_faulted_runs_keep_every_constraint(safety_checker):
    """Random trees with stops, slow robots and failures: g ≤ 0 at every sample."""
    filtered = scaled = 0
    for sc in _faulted_runs(12, 500):
        run = qf.simulate(sc, qf.QPSafetyFilter(safety="sampled"))
        rep = safety_checker(run)
        filtered += rep.filtered
        scaled += rep.scaled
    assert filtered > 1000          # the filter had work to do


@pytest.mark.parametrize("backend", [pytest.param(b, marks=pytest.mark.skipif(
    not installed(b), reason=f"QP backend {b!r} is not installed")) for b in BACKENDS[1:]])
def test_every_backend_keeps_the_guarantee(backend, safety_checker):
    for sc in _faulted_runs(2, 900, sizes=(5, 8), duration=25.0):
        run = qf.simulate(sc, qf.QPSafetyFilter(backend=backend, safety="sampled"))
        safety_checker(run)
        ref = qf.simulate(sc, qf.QPSafetyFilter(backend="exact", safety="sampled"))
        np.testing.assert_allclose(run.positions, ref.positions, rtol=0, atol=1e-5)


def test_the_paper_filter_breaks_constraints_the_sampled_one_keeps():
    """The measured failure of the paper's condition, and its cure, on one tree."""
    sc = qf.scenarios.random_tree(8, seed=511821, goal_distance=8, duration=60, jitter=0.05,
                                  faults=[qf.Stop("R6", 5.4507, 9.5892)])
    paper = qf.simulate(sc, qf.QPSafetyFilter())
    sampled = qf.simulate(sc, qf.QPSafetyFilter(safety="sampled"))
    assert paper.edge_distances().max() > 1.65
    assert sampled.constraint_values.max() <= 0
    assert np.isfinite(qf.metrics.summary(sampled)["lead_time_to_goal"])


def test_no_row_means_the_closed_form_command():
    """Fig. 1 with no fault: no row ever binds, so both filters run eq. 3 exactly."""
    sc = qf.scenarios.paper_fig1()
    cf = qf.simulate(sc, qf.ClosedFormSwitching())
    for safety in ("paper", "sampled"):
        run = qf.simulate(sc, qf.QPSafetyFilter(safety=safety))
        np.testing.assert_allclose(run.positions, cf.positions, rtol=0, atol=1e-12)
        assert qf.metrics.summary(run)["mode_switches"] == qf.metrics.summary(cf)["mode_switches"]
        s, c = qf.metrics.summary(run), qf.metrics.summary(cf)
        assert s["lead_time_to_goal"] == c["lead_time_to_goal"]


def test_sensing_noise_with_a_margin_keeps_the_paper_line(safety_checker):
    """§VI with noise σ = 5 mm and latency 50 ms: a margin of 2 cm covers both."""
    noisy = qf.Sensing(noise_std=0.005, latency=0.05)
    sc = qf.scenarios.paper_line(sensing=noisy)
    for seed in range(3):
        run = qf.simulate(sc, qf.QPSafetyFilter(safety="sampled", margin=0.02), seed=seed)
        safety_checker(run, exact_views=False)


def test_what_the_guarantee_does_not_cover_is_refused():
    sc = qf.scenarios.paper_line(n=2, stop_robot=None)
    r = 1.6
    mine = qf.ConvexConstraint("R2", "R1", g=lambda a, b: float(np.sum((a - b) ** 2) - r * r),
                               grad_source=lambda a, b: 2 * (a - b),
                               grad_target=lambda a, b: 2 * (b - a), threshold=-0.5)
    custom = sc.replace(constraints=qf.ConstraintGraph([mine]))
    with pytest.raises(qf.InvalidInputError, match="R2->R1 has no curvature bound"):
        qf.simulate(custom, qf.QPSafetyFilter(safety="sampled"))
    bounded = sc.replace(constraints=qf.ConstraintGraph([
        qf.ConvexConstraint("R2", "R1", g=mine.g, grad_source=mine.grad_source,
                            grad_target=mine.grad_target, threshold=-0.5, curvature=2.0)]))
    qf.simulate(bounded.replace(duration=1.0), qf.QPSafetyFilter(safety="sampled"))
    with pytest.raises(qf.InvalidInputError, match=r"R2->R1 \(ConvexConstraint\) does not say "
                                                   "how a view error changes its g"):
        qf.simulate(bounded, qf.QPSafetyFilter(safety="sampled", margin=0.01))
    with pytest.raises(qf.InvalidInputError, match="curvature"):
        qf.ConvexConstraint("R2", "R1", g=mine.g, grad_source=mine.grad_source,
                            grad_target=mine.grad_target, curvature=-1.0)


def _away_from_leader(scenario):
    """A nominal that drives every robot straight away from its leader at full speed."""
    net = scenario.network
    v = scenario.robot.max_speed

    def nominal(views, t):
        d = views.own - views.leader
        d[net.is_lead] = np.array([1.0, 0.0])
        return v * d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)

    return nominal


def _safe_law_plus_noise(scenario, std=0.1):
    """Eq. 3 (k = 1) from the views, plus Gaussian noise of ``std`` [m/s] per axis."""
    net = scenario.network
    rng = np.random.default_rng(0)

    def nominal(views, t):
        from qpformation.model.potentials import gradients
        grad = gradients(views.own, views.leader, net.offset, net.goal, net.is_lead)
        return -grad + rng.normal(0.0, std, size=grad.shape)

    return nominal


def test_any_nominal_keeps_the_sampled_guarantee():
    for sc in _faulted_runs(4, 40, sizes=(4, 10), duration=30.0):
        hostile = qf.QPSafetyFilter(safety="sampled", nominal=_away_from_leader(sc))
        run = qf.simulate(sc, hostile)
        g = run.constraint_values
        assert (g <= 0).all()
        assert (run.info["status"] > 0).any()        # the shield had to act
        noisy_safe = qf.QPSafetyFilter(safety="sampled", nominal=_safe_law_plus_noise(sc))
        assert (qf.simulate(sc, noisy_safe).constraint_values <= 0).all()
    # the modes and rows do not depend on the nominal: without it the same rows arise
    sc = next(_faulted_runs(1, 41))
    q = sc.initial_positions()
    a = control_step(sc, qf.QPSafetyFilter(safety="sampled"), q)
    b = control_step(sc, qf.QPSafetyFilter(safety="sampled", nominal=_away_from_leader(sc)), q)
    np.testing.assert_array_equal(a.modes, b.modes)


def test_a_bad_nominal_is_named():
    sc = qf.scenarios.paper_line()
    q = sc.initial_positions()
    with pytest.raises(qf.InvalidInputError, match="shape \\(3, 2\\)"):
        control_step(sc, qf.QPSafetyFilter(nominal=lambda v, t: np.zeros((2, 2))), q)
    with pytest.raises(qf.InvalidInputError, match="robot 'R2' is not finite"):
        control_step(sc, qf.QPSafetyFilter(
            nominal=lambda v, t: np.array([[0, 0], [np.nan, 0], [0, 0]])), q)
    with pytest.raises(qf.InvalidInputError, match="raised ZeroDivisionError"):
        control_step(sc, qf.QPSafetyFilter(nominal=lambda v, t: 1 / 0), q)
    with pytest.raises(qf.InvalidInputError, match="callable"):
        qf.QPSafetyFilter(nominal=3)


@settings(max_examples=300)
@given(_step_case(), st.floats(0.0, 1.0), st.booleans())
def test_give_keeps_the_one_step_guarantee(case, share, with_margin):
    """Give: the keeper's rows held tighter (radius r − give) still keep g ≤ 0 one step on."""
    sc, factor, gain, gamma, _ = case
    net = sc.network
    q = sc.initial_positions()
    g0 = net.constraint_values(q)
    assume((g0 <= 0).all())
    margin = 0.01 if with_margin and all(c.view_margin(0.01) is not None
                                         for c in net.constraints) else 0.0
    # the largest give that, with the margin, keeps every keeper outside r_c:
    # (2rε − ε²) + (2r·give − give²) < r² − r_c²
    room = [c.radius - np.sqrt(c.radius**2 - (c.radius**2 - c.critical_radius**2
                                              - (2 * c.radius * margin - margin**2)))
            for c in net.constraints if isinstance(c, qf.RangeConstraint)]
    # and leaves every range edge's set-points inside r − give − margin
    sp = sc.formation.setpoints()
    room += [c.radius - margin - float(np.linalg.norm(np.subtract(sp[c.target], sp[c.source])))
             for c in net.constraints if isinstance(c, qf.RangeConstraint)]
    assume(room and min(room) > 0)
    give = 0.99 * share * min(room)
    assume(give > 0)
    ctrl = qf.QPSafetyFilter(gain=gain, safety="sampled", gamma=gamma, give=give,
                             margin=margin)
    out = control_step(sc, ctrl, q)
    g1 = _next_g(sc, out.u, factor, q)
    assert (g1 <= 0).all(), f"g(k+1) = {g1.max()} from g(k) = {g0[np.argmax(g1)]}"
    g_free = _next_g(sc, out.u, np.ones(len(q)), q)
    assert (g_free <= np.minimum(0.0, (1 - gamma) * g0) + 1e-9).all()


@pytest.mark.parametrize("give", [0.0, 0.05, 0.2])
def test_with_give_the_keeper_holds_the_edge_shorter_and_closes_it(give):
    """The lead, the keeper of R2 -> R1, waits for its stopped follower at r − give.

    With the follower stopped from the start the lead drives off and halts where its
    range row binds: r = 1.6 m without give, r − give with it (to within the sampled
    fixed point's slack); the follower, free again, catches up and both reach the goal.
    """
    sc = qf.scenarios.paper_line(n=2, stop_robot="R2", stop_start=0.0, stop_duration=30.0,
                                 duration=80.0)
    run = qf.simulate(sc, qf.QPSafetyFilter(safety="sampled", give=give))
    k = int(np.searchsorted(run.t, 29.0))
    d = np.linalg.norm(run.positions[k, 0] - run.positions[k, 1])
    assert abs(d - (1.6 - give)) < 2e-3, d
    assert run.constraint_values.max() <= 0
    assert np.linalg.norm(run.positions[-1, 0] - np.asarray(sc.formation.goal)) < 1e-2


def test_bad_give_is_named():
    with pytest.raises(qf.InvalidInputError, match="give"):
        qf.QPSafetyFilter(safety="sampled", give=-0.1)
    with pytest.raises(qf.InvalidInputError, match="give applies to safety='sampled' only"):
        qf.QPSafetyFilter(give=0.1)
    sc = qf.scenarios.paper_line(n=2, stop_robot=None)
    for give in (0.31, 0.35, 3.0, 3.3, 5.0):      # past the band; past r + r_c; past 2r
        with pytest.raises(qf.InvalidInputError, match=rf"give={give}\): constraint R2->R1: "
                                                       r"give must be in \[0, r - r_c\)"):
            qf.simulate(sc, qf.QPSafetyFilter(safety="sampled", give=give))
    with pytest.raises(qf.InvalidInputError, match=r"give=0.2, margin=0.15\): constraint R2->R1 "
                                                   "would be held inside its critical region"):
        qf.simulate(sc, qf.QPSafetyFilter(safety="sampled", give=0.2, margin=0.15))
    qf.simulate(sc.replace(duration=1.0), qf.QPSafetyFilter(safety="sampled", give=0.2,
                                                            margin=0.05))


@pytest.mark.parametrize("spacing", [1.0, 1.2, 1.45, 1.55])
@pytest.mark.parametrize("give", [0.05, 0.1, 0.25])
def test_a_give_that_puts_a_setpoint_beyond_its_limit_is_refused(spacing, give):
    """Set-points ``spacing`` apart must lie inside ``r − give`` for the keeper to rest there."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.errors.CriticalSetpointWarning)
        sc = qf.scenarios.paper_line(n=3, spacing=spacing, stop_robot=None, duration=0.5)
    ctrl = qf.QPSafetyFilter(safety="sampled", give=give)
    if spacing >= 1.6 - give:
        with pytest.raises(qf.InvalidInputError,
                           match=rf"give={give}, margin=0.0\): the set-points of constraint "
                                 rf"R2->R1 are {spacing:.4g} m apart"):
            qf.simulate(sc, ctrl)
    else:
        qf.simulate(sc, ctrl)
