"""The seams around the sampled filter's one-step theorem, each checked over a space of inputs.

The theorem itself (``docs/design.md``, the sampled filter) is checked in
``test_qp_sampled.py``; these are the assumptions it rests on, each made true by the
code or refused by it: a failed robot's last message is the one of the sample at which
it stops (at any ``dt`` and fault time); what a controller sees cannot move the robots;
rounding is covered at any coordinate offset; a user's curvature bound is the joint one
and is probed; a fault's speed factor lies in ``[0, 1]``; a backend that gives up does
not end the run; and a keeper holding a give can always close in on its source.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import qpformation as qf
from qpformation.errors import SampledFixedPointWarning
from qpformation.model.faults import first_sample

PERIODS = [0.01, 0.02, 0.03, 0.05, 0.06, 0.07, 0.1, 0.15, 0.2, 0.3]

# the random scenarios here are built to sit on boundaries: their set-point, band and
# fixed-point warnings are expected (the one test about a warning records its own)
pytestmark = pytest.mark.filterwarnings("ignore::qpformation.errors.QPFormationWarning")


def _line(n=3, dt=0.05, faults=(), duration=3.0, max_speed=0.5):
    return qf.scenarios.paper_line(n=n, stop_robot=None, faults=list(faults), dt=dt,
                                   duration=duration, max_speed=max_speed)


# -- 1. a failure's stop sample, one computation --------------------------------------
@given(dt=st.sampled_from(PERIODS), hundredths=st.integers(1, 300))
@settings(max_examples=300)
def test_first_sample_is_the_first_grid_time_at_or_after(dt, hundredths):
    at = hundredths / 100
    k = first_sample(at, dt)
    grid = np.arange(k + 2, dtype=np.float64) * dt          # the simulator's own times
    assert grid[k] >= at and (k == 0 or grid[k - 1] < at)


@given(dt=st.sampled_from(PERIODS), steps=st.integers(2, 40), off=st.sampled_from([0.0, 0.004]),
       who=st.sampled_from(["R1", "R2"]), sampled=st.booleans())
@settings(max_examples=80)
def test_a_failed_robots_views_stay_exact_at_any_dt_and_fault_time(dt, steps, off, who, sampled):
    """Perfect sensing and a ``Fail``: every view equals the truth at every sample.

    The fault times are those a user types (two decimals), on the control grid or
    off it. The robot stops at ``first_sample(at, dt)`` in the simulator and its last
    message is that sample's, whatever the rounding of ``k·dt`` against ``at``.
    """
    at = round(steps * dt + off, 2)
    sc = _line(dt=dt, faults=[qf.Fail(who, at=at)], duration=at + 4 * dt)
    ctrl = (qf.QPSafetyFilter(safety="sampled") if sampled else qf.ClosedFormSwitching())
    env = qf.FormationEnv(sc, ctrl)
    views = env.reset()
    net = sc.network
    while True:
        q = env.positions
        np.testing.assert_array_equal(views.source, q[net.source])
        np.testing.assert_array_equal(views.target, q[net.target])
        lead = net.is_lead
        np.testing.assert_array_equal(views.leader[~lead], q[net.leader][~lead])
        if env.done:
            break
        views, _ = env.step()
    res = env.result()
    stopped = np.flatnonzero(res.speed_factor[:, net.index(who)] == 0.0)
    assert stopped[0] == first_sample(at, dt)


def test_two_robots_fleeing_a_failure_keep_their_range():
    """The adversarial pair: the source fails at 0.33 s with dt = 0.03 (11·dt < 0.33)."""
    dt, r, v = 0.03, 1.0, 1.0
    sc = qf.Scenario(
        formation=qf.FormationGraph("A", (-5.0, 0.0), [("A", "B", (0.5, 0.0))]),
        constraints=qf.ConstraintGraph([qf.RangeConstraint("B", "A", r, 0.6)]),
        initial={"A": (0.0, 0.0), "B": (r - 2.5 * v * dt, 0.0)},
        robot=qf.SingleIntegrator(v), faults=[qf.Fail("A", at=0.33)], duration=0.6, dt=dt)

    def flee(views, t):
        u = np.zeros((2, 2))
        if t > 0.30 - 1e-12:
            u[0], u[1] = (-v, 0.0), (v, 0.0)
        return u

    res = qf.simulate(sc, qf.QPSafetyFilter(safety="sampled", gamma=1.0, nominal=flee))
    assert res.constraint_values.max() <= 0.0, res.edge_distances().max() / r


# -- 2. views cannot change the state ---------------------------------------------------
@given(field=st.sampled_from(["own", "leader", "source", "target"]),
       op=st.sampled_from(["add", "scale", "assign"]))
@settings(max_examples=24)
def test_a_nominal_that_writes_into_its_views_is_refused_and_moves_nothing(field, op):
    sc = _line(duration=0.5)

    def meddle(views, t):
        a = getattr(views, field)
        if op == "add":
            a[0] += 0.5
        elif op == "scale":
            a *= 2.0
        else:
            a[:] = 0.0
        return np.zeros((sc.network.n, 2))

    with pytest.raises(qf.InvalidInputError, match="read-only"):
        qf.simulate(sc, qf.QPSafetyFilter(safety="sampled", nominal=meddle))


@given(field=st.sampled_from(["own", "leader", "source", "target", "leader_velocity",
                              "source_velocity"]))
@settings(max_examples=12)
def test_an_env_user_cannot_move_the_robots_through_an_observation(field):
    sc = _line(duration=0.5)
    env = qf.FormationEnv(sc, qf.QPSafetyFilter(safety="sampled"))
    views = env.reset()
    before = env.positions
    with pytest.raises(ValueError, match="read-only"):
        getattr(views, field)[...] = 123.0
    np.testing.assert_array_equal(env.positions, before)
    views, _ = env.step()
    ref = qf.FormationEnv(sc, qf.QPSafetyFilter(safety="sampled"))
    ref.reset()
    ref.step()
    np.testing.assert_array_equal(env.positions, ref.positions)


# -- 3. rounding at any offset -----------------------------------------------------------
@given(exponent=st.integers(3, 7), mantissa=st.floats(1.0, 9.9), angle=st.floats(0, 6.28),
       radius=st.sampled_from([0.3, 1.0, 5.0]), gamma=st.sampled_from([0.2, 0.5, 1.0]),
       gain=st.sampled_from([1.0, 10.0, 1000.0]), speed=st.sampled_from([0.2, 1.0, 5.0]),
       dt=st.sampled_from([0.01, 0.05, 0.2]))
@settings(max_examples=60)
def test_a_robot_pressed_against_an_obstacle_far_from_the_origin_never_enters_it(
        exponent, mantissa, angle, radius, gamma, gain, speed, dt):
    """UTM-like coordinates: ``ε_num`` grows with them, so rounding of ``q + dt·u`` is covered."""
    X = mantissa * 10.0**exponent
    d = np.array([np.cos(angle), np.sin(angle)])
    c = np.array([X, 0.5 * X]) + (radius + 0.3) * d
    goal = np.array([X, 0.5 * X]) + (2 * radius + 1.3) * d
    sc = qf.Scenario(
        formation=qf.FormationGraph("A", tuple(goal), []),
        constraints=qf.ConstraintGraph([qf.ObstacleConstraint("A", tuple(c), radius,
                                                              radius + 0.301)]),
        initial={"A": (X, 0.5 * X)}, robot=qf.SingleIntegrator(speed), duration=200 * dt,
        dt=dt)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.QPFormationWarning)
        res = qf.simulate(sc, qf.QPSafetyFilter(safety="sampled", gamma=gamma, gain=gain))
    assert res.constraint_values.max() <= 0.0


@given(seed=st.integers(0, 10_000), exponent=st.integers(4, 7))
@settings(max_examples=12)
def test_a_faulted_tree_far_from_the_origin_keeps_every_constraint(seed, exponent):
    sc = qf.scenarios.random_faulted_tree(6, seed=seed, duration=15.0)
    shift = np.array([3.3, -7.1]) * 10.0**exponent
    moved = sc.replace(
        initial={r: tuple(np.add(p, shift)) for r, p in sc.initial.items()},
        formation=qf.FormationGraph(sc.formation.lead,
                                    tuple(np.add(sc.formation.goal, shift)),
                                    list(sc.formation.edges)))
    res = qf.simulate(moved, qf.QPSafetyFilter(safety="sampled"))
    assert res.constraint_values.max() <= 0.0


# -- 4. the curvature bound is the joint one, and probed ---------------------------------
def _quadratic(H, c):
    """``g = ½xᵀHx + c`` in ``x = (q_s, q_t)``, with its gradients."""
    def g(qs, qt):
        x = np.concatenate([qs, qt])
        return float(0.5 * x @ H @ x + c)

    def gs(qs, qt):
        return (H @ np.concatenate([qs, qt]))[:2]

    def gt(qs, qt):
        return (H @ np.concatenate([qs, qt]))[2:]

    return g, gs, gt


@given(seed=st.integers(0, 2**31), L=st.floats(0.0, 6.0))
@settings(max_examples=150)
def test_a_curvature_the_joint_hessian_disproves_is_refused(seed, L):
    rng = np.random.default_rng(seed)
    M = rng.normal(0.0, 1.5, size=(4, 4))
    H = 0.5 * (M + M.T)
    top = float(np.linalg.eigvalsh(H)[-1])
    assume(abs(top - 2 * L) > 1e-2 * (1 + 2 * L))
    g, gs, gt = _quadratic(H, -1.0)
    if top > 2 * L:
        with pytest.raises(qf.InvalidInputError, match="is not a bound of g"):
            qf.ConvexConstraint("A", "B", g, gs, gt, threshold=-0.5, curvature=L)
    else:
        qf.ConvexConstraint("A", "B", g, gs, gt, threshold=-0.5, curvature=L)


@given(seed=st.integers(0, 2**31), sideways=st.floats(0.0, 1.0))
@settings(max_examples=80)
def test_the_one_step_theorem_holds_with_the_joint_bound_whatever_the_per_robot_one(
        seed, sideways):
    """``g = 2‖d‖² − ½‖q_s + q_t − s0‖² − ρ²``: 3 in each robot, 8 jointly (so L = 4).

    It is not convex; the theorem needs only ``∇²g ⪯ 2L·I`` jointly. Two robots near
    its boundary are sent apart sideways at full speed, with a random share of the
    motion along the separation.
    """
    rng = np.random.default_rng(seed)
    s0 = rng.normal(0, 0.5, 2)
    rho = 1.0
    H = np.block([[3 * np.eye(2), -5 * np.eye(2)], [-5 * np.eye(2), 3 * np.eye(2)]])
    g0 = 0.25 * s0 @ s0 * 0 - rho**2

    def g(qs, qt):
        return float(2 * np.sum((qt - qs) ** 2) - 0.5 * np.sum((qs + qt - s0) ** 2) - rho**2)

    def gs(qs, qt):
        return -4 * (qt - qs) - (qs + qt - s0)

    def gt(qs, qt):
        return 4 * (qt - qs) - (qs + qt - s0)

    assert float(np.linalg.eigvalsh(H)[-1]) == pytest.approx(8.0) and g0 < 0
    with pytest.raises(qf.InvalidInputError, match="eigenvalue 8"):
        qf.ConvexConstraint("A", "B", g, gs, gt, threshold=-0.5, curvature=3.0)
    con = qf.ConvexConstraint("A", "B", g, gs, gt, threshold=-0.5, curvature=4.0)
    # place the pair just inside g = 0, the midpoint at s0/2
    ang = rng.uniform(0, 2 * np.pi)
    e = np.array([np.cos(ang), np.sin(ang)])
    half = float(np.sqrt(rho**2 / 8.0)) * 0.999          # 2‖2h e‖² = 8h² = ρ²
    qs, qt = s0 / 2 - half * e, s0 / 2 + half * e
    perp = np.array([-e[1], e[0]])
    push = sideways * perp + (1 - sideways) * e
    sc = qf.Scenario(formation=qf.FormationGraph("A", tuple(qs), [("A", "B", tuple(qt - qs))]),
                     constraints=qf.ConstraintGraph([con]),
                     initial={"A": tuple(qs), "B": tuple(qt)},
                     robot=qf.SingleIntegrator(1.0), dt=0.1, duration=0.1)

    def apart(views, t):
        return np.array([-push, push])

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.QPFormationWarning)
        res = qf.simulate(sc, qf.QPSafetyFilter(safety="sampled", gamma=1.0, nominal=apart))
    assert res.constraint_values.max() <= 0.0


# -- 5. a fault's speed factor lies in [0, 1] --------------------------------------------
@given(factor=st.one_of(st.floats(-5.0, -1e-9), st.floats(1.0 + 1e-9, 10.0),
                        st.just(float("nan")), st.just(float("inf"))),
       start=st.floats(0.0, 1.0), dt=st.sampled_from(PERIODS))
@settings(max_examples=60)
def test_a_fault_with_a_speed_factor_outside_0_1_is_named_at_its_first_sample(factor, start,
                                                                            dt):
    from dataclasses import dataclass

    @dataclass(frozen=True)
    class Wild(qf.Fault):
        def speed_factor(self):
            return factor

    sc = _line(dt=dt, faults=[Wild("R2", start=start, duration=1.0)], duration=2.0)
    t = first_sample(start, dt) * dt
    with pytest.raises(qf.InvalidInputError,
                       match=rf"Wild\(robot='R2'.*at t = {t:g} s: speed_factor\(\) is "):
        qf.simulate(sc, qf.ClosedFormSwitching())


# -- 6. a backend that gives up ----------------------------------------------------------
class _Flaky:
    """OSQP that raises on every third solve (a backend giving up now and then)."""

    name = "flaky"

    def __init__(self):
        self.inner = qf.qp.make_backend("osqp")
        self.silenced = self.inner.silenced
        self.calls = 0

    def solve(self, P, q, A, b, key=None):
        self.calls += 1
        if self.calls % 3 == 0:
            raise RuntimeError("optimal_inaccurate")
        return self.inner.solve(P, q, A, b, key=key)


@pytest.mark.parametrize("seed", [0, 3, 7])
def test_a_sampled_run_goes_on_when_its_backend_gives_up(seed):
    sc = qf.scenarios.random_faulted_tree(10, seed=seed, duration=30.0)
    ctrl = qf.QPSafetyFilter(backend="osqp", safety="sampled")
    ctrl.reset(sc.network, sc.dt)
    flaky = ctrl._backend = _Flaky()
    ctrl.reset = lambda network, dt: None                   # keep the flaky backend
    with pytest.warns(qf.QPFormationWarning, match="gave up on a robot's QP"):
        res = qf.simulate(sc, ctrl)
    assert flaky.calls >= 300
    assert res.constraint_values.max() <= 0.0
    decided = res.info["status"] == int(qf.qp.QPStatus.DECIDED_EXACTLY)
    assert decided.sum() > 0                # the solves it gave up on as built
    assert qf.metrics.summary(res)["exact_decisions"] == decided.sum()


# -- 7. give: safe and live ----------------------------------------------------------------
@given(factor=st.floats(0.0, 0.9), give=st.floats(0.02, 0.29), slow=st.floats(2.0, 12.0))
@settings(max_examples=25)
def test_a_keeper_with_a_give_closes_in_on_its_source_after_being_slowed(factor, give, slow):
    """B keeps its leader A; B slowed lets A stretch the edge to r, past B's r − give.

    B's rows are then in recovery of its give: it must be able to close in (asked to do
    it in one step, it would find no scale and stand still for good).
    """
    sc = qf.Scenario(
        formation=qf.FormationGraph("A", (8.0, 0.0), [("A", "B", (-1.0, 0.0))]),
        constraints=qf.ConstraintGraph([qf.RangeConstraint("A", "B", 1.6, 1.3)]),
        initial={"A": (0.0, 0.0), "B": (-1.0, 0.0)},
        faults=[qf.Slow("B", start=2.0, duration=slow, factor=factor)], duration=80.0)
    res = qf.simulate(sc, qf.QPSafetyFilter(safety="sampled", give=give))
    assert res.constraint_values.max() <= 0.0
    assert np.linalg.norm(res.positions[-1, 0] - [8.0, 0.0]) < qf.metrics.GOAL_TOLERANCE
    assert (res.info["scale"][int(40 / sc.dt):, 1] > 0).all()


@given(gamma=st.floats(0.01, 1.0), dt=st.sampled_from([0.05, 0.1, 0.2]),
       speed=st.sampled_from([0.2, 1.0, 2.0]))
@settings(max_examples=40)
def test_a_gamma_that_holds_edges_inside_their_safe_region_is_warned(gamma, dt, speed):
    sc = _line(dt=dt, max_speed=speed, duration=dt)
    fixed = -2.0 * 2.0 * dt * dt * speed * speed / gamma       # g* of a range edge, L = 2
    delta = 1.3**2 - 1.6**2
    assume(abs(fixed - delta) > 1e-6)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        qf.simulate(sc, qf.QPSafetyFilter(safety="sampled", gamma=gamma))
    warned = any(issubclass(w.category, SampledFixedPointWarning) for w in seen)
    assert warned == (fixed < delta)
