"""The closed-form switched law (§V, eqs. 3–6), mode classification, decentralisation.

Expected values are derived here by hand from the paper's formulas (range
constraint ``g = ‖q_s − q_t‖² − r²``, ``∂g/∂q_t = 2(q_t − q_s)``; ``∇φ = q − q_goal``
for the lead, ``q − (q_leader + offset)`` for a follower), not copied from outputs.
"""

from __future__ import annotations

import numpy as np
import pytest

import qpformation as qf
from qpformation.controllers import control_step
from qpformation.model.modes import classify

R, RC = 1.6, 1.3
DELTA = RC**2 - R**2                       # −0.87 m²
S, C, U = qf.Mode.SAFE, qf.Mode.CRITICAL, qf.Mode.UNSAFE


def star(goal: tuple[float, float] = (0.3, 0.4)) -> qf.Scenario:
    """Lead T at the centre; followers A, B, C, D around it; T keeps all four in range."""
    formation = qf.FormationGraph(lead="T", goal=goal, edges=[
        ("T", "A", (1.0, 0.0)), ("T", "B", (0.0, 1.0)),
        ("T", "C", (-1.0, 0.0)), ("T", "D", (0.0, -1.0))])
    constraints = qf.ConstraintGraph([
        qf.RangeConstraint(x, "T", radius=R, critical_radius=RC) for x in "ABCD"])
    initial = {"T": (0.0, 0.0), "A": (1.0, 0.0), "B": (0.0, 1.0), "C": (-1.0, 0.0),
               "D": (0.0, -1.0)}
    return qf.Scenario(formation=formation, constraints=constraints, initial=initial)


def positions(**where: tuple[float, float]) -> np.ndarray:
    base = {"T": (0.0, 0.0), "A": (1.0, 0.0), "B": (0.0, 1.0), "C": (-1.0, 0.0),
            "D": (0.0, -1.0)}
    base.update(where)
    return np.array([base[r] for r in "TABCD"], dtype=float)


# ---------------------------------------------------------------- classification


def test_classify_regions_and_boundaries() -> None:
    delta = np.full(6, -0.5)
    g = np.array([-1.0, -0.5, -0.1, 0.0, 0.2, -0.7])
    target = np.array([0, 1, 1, 2, 3, 3])
    modes, active = classify(g, delta, target, 5)
    # g = δ is active (critical); g = 0 is violated (unsafe); robot 4 has no constraint
    np.testing.assert_array_equal(active, [False, True, True, True, True, False])
    np.testing.assert_array_equal(modes, [S, C, U, U, S])


def test_modes_at_exact_region_boundaries() -> None:
    sc = star()
    net = sc.network
    at_rc = control_step(sc, qf.ClosedFormSwitching(), positions(A=(RC, 0.0)))
    at_r = control_step(sc, qf.ClosedFormSwitching(), positions(A=(R, 0.0)))
    e = net.constraints.index(next(c for c in net.constraints if c.source == "A"))
    assert at_rc.g[e] == net.delta[e] and at_rc.modes[net.index("T")] == C
    assert at_r.g[e] == 0.0 and at_r.modes[net.index("T")] == U


def test_constraint_values_reported() -> None:
    sc = star()
    out = control_step(sc, qf.ClosedFormSwitching(),
                          positions(A=(1.35, 0.0), B=(0.0, -1.4), C=(-1.7, 0.0)))
    # g = d² − r²: 1.35² − 2.56, 1.4² − 2.56, 1.7² − 2.56, 1 − 2.56
    np.testing.assert_allclose(out.g, [-0.7375, -0.6, 0.33, -1.56], atol=1e-12)
    np.testing.assert_array_equal(out.active, [True, True, True, False])


# ---------------------------------------------------------------- the three laws


def test_safe_law_eq3() -> None:
    sc = star(goal=(3.0, 4.0))
    k = 0.7
    q = positions(T=(0.1, -0.2), A=(1.3, 0.1), B=(0.2, 0.9))
    out = control_step(sc, qf.ClosedFormSwitching(gain=k), q)
    assert np.all(out.modes == S) and np.all(np.isnan(out.alpha))
    expected = {
        "T": -k * np.array([0.1 - 3.0, -0.2 - 4.0]),                  # q − q_goal
        "A": -k * np.array([1.3 - (0.1 + 1.0), 0.1 - (-0.2 + 0.0)]),  # q − (q_T + offset)
        "B": -k * np.array([0.2 - 0.1, 0.9 - (-0.2 + 1.0)]),
        "C": -k * np.array([-1.0 - (0.1 - 1.0), 0.0 - (-0.2)]),
        "D": -k * np.array([0.0 - 0.1, -1.0 - (-0.2 - 1.0)]),
    }
    for i, r in enumerate("TABCD"):
        np.testing.assert_allclose(out.u[i], expected[r], atol=1e-12)


def test_critical_law_eq5_nearest_with_alpha_bound_eq6() -> None:
    # T at the origin, goal (0.3, 0.4): ∇φ = (−0.3, −0.4), ‖∇φ‖² = 0.25.
    # A at 1.35 m (g = −0.7375), B at 1.4 m below (g = −0.6): both active, B nearest.
    # ∇g_B = 2(q_T − q_B) = (0, 2.8); ∇φ·∇g_B = −1.12 < 0, so
    # α = min(1, 0.9 · 0.25 / 1.12) = 0.2008928...
    k = 1.0
    out = control_step(star(), qf.ClosedFormSwitching(gain=k),
                          positions(A=(1.35, 0.0), B=(0.0, -1.4)))
    assert out.modes[0] == C
    alpha = 0.9 * 0.25 / 1.12
    assert out.alpha[0] == pytest.approx(alpha, rel=1e-12)
    np.testing.assert_allclose(out.u[0], -k * (alpha * np.array([0.0, 2.8])
                                               + np.array([-0.3, -0.4])), atol=1e-12)
    # the positive projection eq. 6 guarantees: ∇φ·u = −k(1 − β)‖∇φ‖²
    assert out.u[0] @ np.array([-0.3, -0.4]) == pytest.approx(-k * 0.1 * 0.25, rel=1e-9)


def test_critical_law_eq5_sum_option() -> None:
    # same positions, critical="sum": ∇g* = ∇g_A + ∇g_B = (−2.7, 0) + (0, 2.8)
    # ∇φ·∇g* = 0.81 − 1.12 = −0.31; α = min(1, 0.9 · 0.25 / 0.31) = 0.7258...
    k = 2.0
    out = control_step(star(), qf.ClosedFormSwitching(gain=k, critical="sum"),
                          positions(A=(1.35, 0.0), B=(0.0, -1.4)))
    alpha = 0.9 * 0.25 / 0.31
    assert out.modes[0] == C and out.alpha[0] == pytest.approx(alpha, rel=1e-12)
    np.testing.assert_allclose(out.u[0], -k * (alpha * np.array([-2.7, 2.8])
                                               + np.array([-0.3, -0.4])), atol=1e-12)


def test_alpha_is_alpha_max_when_constraint_helps() -> None:
    # B at 1.4 m *above*: ∇g_B = (0, −2.8), ∇φ·∇g_B = 1.12 > 0, so α = α_max (eq. 6)
    for amax in (1.0, 0.4):
        out = control_step(star(), qf.ClosedFormSwitching(alpha_max=amax),
                              positions(B=(0.0, 1.4)))
        assert out.modes[0] == C and out.alpha[0] == amax
        np.testing.assert_allclose(out.u[0], -(amax * np.array([0.0, -2.8])
                                               + np.array([-0.3, -0.4])), atol=1e-12)


def test_alpha_capped_by_alpha_max_when_bound_is_loose() -> None:
    # goal (3, 4): ‖∇φ‖² = 25, ∇φ·∇g_B = −4·2.8 = −11.2; 0.9·25/11.2 > 1, so α = 1
    out = control_step(star(goal=(3.0, 4.0)), qf.ClosedFormSwitching(),
                          positions(B=(0.0, -1.4)))
    assert out.alpha[0] == 1.0
    np.testing.assert_allclose(out.u[0], -(np.array([0.0, 2.8]) + np.array([-3.0, -4.0])),
                               atol=1e-12)


def test_beta_scales_the_bound() -> None:
    out = control_step(star(), qf.ClosedFormSwitching(beta=0.5),
                          positions(B=(0.0, -1.4)))
    assert out.alpha[0] == pytest.approx(0.5 * 0.25 / 1.12, rel=1e-12)


def test_unsafe_law_eq4_sums_active_gradients_only() -> None:
    # A at 1.7 m (g = 0.33 ≥ 0: violated), B at 1.4 m (active), C, D at 1 m (inactive)
    # u = −k(∇g_A + ∇g_B) = −k((−3.4, 0) + (0, −2.8)); the potential plays no part
    k = 0.5
    out = control_step(star(), qf.ClosedFormSwitching(gain=k),
                          positions(A=(1.7, 0.0), B=(0.0, 1.4)))
    assert out.modes[0] == U and np.isnan(out.alpha[0])
    np.testing.assert_allclose(out.u[0], [k * 3.4, k * 2.8], atol=1e-12)
    # the followers have no constraints: SAFE, eq. 3
    assert np.all(out.modes[1:] == S)
    np.testing.assert_allclose(out.u[1], -k * np.array([1.7 - 1.0, 0.0]), atol=1e-12)


def test_minimal_alpha_option() -> None:
    # α* = max(0, ∇g*·u_nom) / (k‖∇g*‖²), u_nom = −k∇φ = k(0.3, 0.4), ∇g* = (0, 2.8)
    k = 1.5
    out = control_step(star(), qf.ClosedFormSwitching(gain=k, alpha="minimal"),
                          positions(B=(0.0, -1.4)))
    alpha = (k * 0.4 * 2.8) / (k * 2.8**2)
    assert out.alpha[0] == pytest.approx(alpha, rel=1e-12)
    u = -k * (alpha * np.array([0.0, 2.8]) + np.array([-0.3, -0.4]))
    np.testing.assert_allclose(out.u[0], u, atol=1e-12)
    assert u[1] == pytest.approx(0.0, abs=1e-12)        # ġ* = ∇g*·u = 0 exactly


def test_feedforward_adds_leaders_velocity_to_followers_only() -> None:
    k = 1.0
    sc = star()
    q = positions(A=(1.2, 0.0), B=(0.0, -1.4))           # T CRITICAL, followers SAFE
    vel = np.array([[0.1, -0.05], [9.0, 9.0], [9.0, 9.0], [9.0, 9.0], [9.0, 9.0]])
    plain = control_step(sc, qf.ClosedFormSwitching(gain=k), q, velocities=vel)
    ff = control_step(sc, qf.ClosedFormSwitching(gain=k, feedforward=True), q,
                         velocities=vel)
    # followers: u = −k∇φ + q̇_T (§III)
    np.testing.assert_allclose(ff.u[1], -k * np.array([1.2 - 1.0, 0.0]) + vel[0], atol=1e-12)
    np.testing.assert_allclose(ff.u[1:] - plain.u[1:], np.tile(vel[0], (4, 1)), atol=1e-12)
    # the lead has no leader: unchanged
    np.testing.assert_array_equal(ff.u[0], plain.u[0])


def test_feedforward_not_in_unsafe_law() -> None:
    formation = qf.FormationGraph(lead="L", goal=(0.0, 5.0), edges=[("L", "F", (0.0, -1.0))])
    cons = qf.ConstraintGraph([qf.RangeConstraint("L", "F")])      # F keeps L in range
    sc = qf.Scenario(formation=formation, constraints=cons,
                     initial={"L": (0.0, 0.0), "F": (0.0, -1.0)})
    q = np.array([[0.0, 0.0], [0.0, -1.8]])                          # g = 0.68: F UNSAFE
    vel = np.array([[0.0, 0.2], [0.0, 0.0]])
    out = control_step(sc, qf.ClosedFormSwitching(feedforward=True), q, velocities=vel)
    assert out.modes[1] == U
    np.testing.assert_allclose(out.u[1], -2.0 * np.array([0.0, -1.8]), atol=1e-12)


def chain() -> qf.Scenario:
    """L (lead) → M → F one metre apart; M keeps F within 1.6 m (critical from 1.3 m)."""
    formation = qf.FormationGraph(lead="L", goal=(0.0, 5.0), edges=[
        ("L", "M", (0.0, -1.0)), ("M", "F", (0.0, -1.0))])
    cons = qf.ConstraintGraph([qf.RangeConstraint("F", "M", radius=R, critical_radius=RC)])
    return qf.Scenario(formation=formation, constraints=cons,
                       initial={"L": (0.0, 0.0), "M": (0.0, -1.0), "F": (0.0, -2.0)})


# M CRITICAL (1.4 m from F), 0.2 m behind its set-point: ∇φ = (0, −0.2), ∇g = (0, 2.8),
# ∇φ·∇g = −0.56 < 0, ‖∇φ‖² = 0.04; L moves back at speed s, f = (0, −s), ∇φ·f = 0.2 s
CHAIN_Q = np.array([[0.0, 0.2], [0.0, -1.0], [0.0, -2.4]])


def test_feedforward_enters_the_eq6_bound() -> None:
    k, beta = 1.0, 0.9
    vel = np.array([[0.0, -0.1], [0.0, 0.0], [0.0, 0.0]])             # ∇φ·f = 0.02 > 0
    out = control_step(chain(), qf.ClosedFormSwitching(gain=k, beta=beta, feedforward=True),
                          CHAIN_Q, velocities=vel)
    assert out.modes[1] == C
    # α = β(‖∇φ‖² − max(0, ∇φ·f)/k)/|∇φ·∇g| = 0.9·(0.04 − 0.02)/0.56
    alpha = beta * (0.04 - 0.02) / 0.56
    assert out.alpha[1] == pytest.approx(alpha, rel=1e-12)
    u = -k * (alpha * np.array([0.0, 2.8]) + np.array([0.0, -0.2])) + vel[0]
    np.testing.assert_allclose(out.u[1], u, atol=1e-12)
    # ∇φ·u = −(1−β)(k‖∇φ‖² − ∇φ·f) = −0.1·0.02 < 0
    assert np.dot([0.0, -0.2], out.u[1]) == pytest.approx(-(1 - beta) * 0.02, rel=1e-9)
    assert not out.info["feedforward_dropped"].any()
    # eq. 6 without the feedforward term would have let φ rise: ∇φ·u = +0.016
    old = beta * 0.04 / 0.56
    u_old = -k * (old * np.array([0.0, 2.8]) + np.array([0.0, -0.2])) + vel[0]
    assert np.dot([0.0, -0.2], u_old) == pytest.approx(0.016, rel=1e-9)


def test_feedforward_that_no_alpha_can_carry_is_dropped() -> None:
    """∇φ·f = 0.06 >= k‖∇φ‖² = 0.04: no α > 0 gives ∇φ·u <= 0 with f; eqs. 5–6 without it."""
    k, beta = 1.0, 0.9
    vel = np.array([[0.0, -0.3], [0.0, 0.0], [0.0, 0.0]])
    out = control_step(chain(), qf.ClosedFormSwitching(gain=k, beta=beta, feedforward=True),
                          CHAIN_Q, velocities=vel)
    plain = control_step(chain(), qf.ClosedFormSwitching(gain=k, beta=beta), CHAIN_Q,
                            velocities=vel)
    assert out.modes[1] == C
    np.testing.assert_array_equal(out.info["feedforward_dropped"], [False, True, False])
    np.testing.assert_array_equal(out.u[1], plain.u[1])
    assert out.alpha[1] == plain.alpha[1] == pytest.approx(beta * 0.04 / 0.56, rel=1e-12)
    assert np.dot([0.0, -0.2], out.u[1]) == pytest.approx(-(1 - beta) * 0.04, rel=1e-9)
    # F, SAFE, keeps §III's feedforward law u = −k∇φ + f, f = M's velocity (0)
    np.testing.assert_allclose(out.u[2], -k * np.array([0.0, -0.4]), atol=1e-12)
    # with any α in (0, 1] the feedforward would have raised φ
    for a in (1e-6, 0.5, 1.0):
        u = -k * (a * np.array([0.0, 2.8]) + np.array([0.0, -0.2])) + vel[0]
        assert np.dot([0.0, -0.2], u) > 0


def test_feedforward_that_helps_leaves_eq6_alone() -> None:
    """∇φ·f < 0 (the leader moves away): the bound is eq. 6's own."""
    vel = np.array([[0.0, 0.1], [0.0, 0.0], [0.0, 0.0]])
    ff = control_step(chain(), qf.ClosedFormSwitching(feedforward=True), CHAIN_Q,
                         velocities=vel)
    plain = control_step(chain(), qf.ClosedFormSwitching(), CHAIN_Q, velocities=vel)
    assert ff.alpha[1] == plain.alpha[1]
    np.testing.assert_allclose(ff.u[1], plain.u[1] + vel[0], atol=1e-15)
    assert "feedforward_dropped" not in plain.info


def test_gain_scales_safe_and_unsafe_commands() -> None:
    q = positions(A=(1.7, 0.0), C=(-0.8, 0.3))
    u1 = control_step(star(), qf.ClosedFormSwitching(gain=1.0), q).u
    u3 = control_step(star(), qf.ClosedFormSwitching(gain=3.0), q).u
    np.testing.assert_allclose(u3, 3.0 * u1, rtol=1e-12)


# ---------------------------------------------------------------- decentralisation


def _view(scenario: qf.Scenario, robot: str) -> set[str]:
    """Robot's local view from the graphs: itself, its leader, its constraints' sources."""
    view = {robot}
    leader = scenario.formation.leader_of(robot)
    if leader is not None:
        view.add(leader)
    view |= {c.source for c in scenario.constraints if c.target == robot}
    return view


def _same(a: qf.controllers.ControlOutput, b: qf.controllers.ControlOutput, i: int) -> bool:
    return (np.array_equal(a.u[i], b.u[i]) and a.modes[i] == b.modes[i]
            and np.array_equal(a.alpha[i], b.alpha[i], equal_nan=True))


@pytest.mark.parametrize("feedforward", [False, True])
@pytest.mark.parametrize("seed", range(4))
def test_moving_a_robot_outside_the_view_changes_nothing(seed: int, feedforward: bool) -> None:
    sc = qf.scenarios.paper_fig1()
    rng = np.random.default_rng(seed)
    ctrl = qf.ClosedFormSwitching(feedforward=feedforward)
    q = sc.initial_positions() + rng.uniform(-0.35, 0.35, size=(5, 2))
    vel = rng.uniform(-0.2, 0.2, size=(5, 2))
    base = control_step(sc, ctrl, q, t=1.0, velocities=vel)
    assert np.any(base.modes != S)             # the jitter puts some robot off SAFE
    checked = 0
    for i, robot in enumerate(sc.robots):
        view = _view(sc, robot)
        for j, other in enumerate(sc.robots):
            if other in view:
                continue
            q2, v2 = q.copy(), vel.copy()
            q2[j] += rng.uniform(-1.0, 1.0, size=2)
            v2[j] += rng.uniform(-1.0, 1.0, size=2)
            moved = control_step(sc, ctrl, q2, t=1.0, velocities=v2)
            assert _same(base, moved, i), f"moving {other} changed {robot}'s command"
            checked += 1
    assert checked >= 10


def test_moving_a_constrained_teammate_outside_the_view() -> None:
    # R5 keeps R4 (constraint R4->R5): R4 is in R5's view, R5 is not in R4's
    sc = qf.scenarios.paper_fig1()
    ctrl = qf.ClosedFormSwitching()
    q = sc.initial_positions()
    i4, i5 = sc.robots.index("R4"), sc.robots.index("R5")
    assert "R5" not in _view(sc, "R4")
    base = control_step(sc, ctrl, q)
    q2 = q.copy()
    q2[i5] += (3.0, 3.0)                       # R5 now far outside every range
    moved = control_step(sc, ctrl, q2)
    assert _same(base, moved, i4)
    assert moved.modes[i5] == U                # while R5 itself sees the violation


def test_moving_a_robot_inside_the_view_changes_the_command() -> None:
    sc = qf.scenarios.paper_fig1()
    ctrl = qf.ClosedFormSwitching()
    q = sc.initial_positions()                 # at the set-points: every robot SAFE
    base = control_step(sc, ctrl, q)
    assert np.all(base.modes == S)
    for i, robot in enumerate(sc.robots):
        for other in sorted(_view(sc, robot) - {robot}):
            j = sc.robots.index(other)
            q2 = q.copy()
            if other == sc.formation.leader_of(robot):
                q2[j] += (0.1, 0.05)           # shifts the set-point: eq. 3 changes
            else:                              # a constraint source: put it 1.45 m away
                d = q[j] - q[i]
                q2[j] = q[i] + 1.45 * d / np.linalg.norm(d)
            moved = control_step(sc, ctrl, q2)
            assert not np.array_equal(base.u[i], moved.u[i]), (
                f"moving {other} (in {robot}'s view) did not change {robot}'s command")
