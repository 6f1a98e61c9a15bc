"""End to end: the §VI experiment (Figs. 5–7) with the closed-form law, and Fig. 1 with a fault.

``qf.scenarios.paper_line()``: R1 (lead) → R2 → R3, offsets (0, −1) m, range
constraints r = 1.6 m, r_c = 1.3 m with each robot keeping its follower, v_max =
0.2 m/s, dt = 0.05 s, 45 s, R3 stopped on [15, 22) s; ``ClosedFormSwitching(gain=1.0)``.
"""

from __future__ import annotations

import numpy as np
import pytest

import qpformation as qf

BLIND = 2.0          # [m] the robots are blind beyond 2 m (§VI)
STOP = (15.0, 22.0)  # [s] R3 stopped


def _index(result: qf.SimResult, t: float) -> int:
    k = int(np.argmin(np.abs(result.t - t)))
    assert abs(result.t[k] - t) < 1e-9, f"no sample at t = {t}"
    return k


def test_paper_scenario_is_the_papers() -> None:
    s = qf.scenarios.paper_line()
    assert s.robots == ("R1", "R2", "R3")
    assert s.formation.lead == "R1" and s.formation.goal == (0.0, 6.0)
    assert [(a, b, o) for a, b, o in s.formation.edges] == [
        ("R1", "R2", (0.0, -1.0)), ("R2", "R3", (0.0, -1.0))]
    # each robot keeps its follower in sight: the leader is the target (Fig. 5b)
    assert [(c.source, c.target) for c in s.constraints] == [("R2", "R1"), ("R3", "R2")]
    assert all(c.radius == 1.6 and c.critical_radius == 1.3 for c in s.constraints)
    np.testing.assert_array_equal(s.initial_positions(), [[0, 0], [0, -1], [0, -2]])
    assert s.robot.max_speed == 0.2 and s.dt == 0.05 and s.duration == 45.0
    assert s.faults == (qf.Stop("R3", start=15.0, duration=7.0),)


def test_no_constraint_edge_longer_than_blind_distance(paper_run: qf.SimResult) -> None:
    d = paper_run.edge_distances()
    assert d.max() < BLIND, f"largest constraint-edge distance {d.max():.4f} m"


def test_leaders_enter_unsafe_while_r3_is_stopped(paper_run: qf.SimResult) -> None:
    r = paper_run
    during = (r.t >= STOP[0]) & (r.t < STOP[1])
    before = r.t < STOP[0]
    for name in ("R1", "R2"):
        i = r.robots.index(name)
        assert np.any(r.modes[during, i] == qf.Mode.UNSAFE), f"{name} never UNSAFE in the stop"
        assert not np.any(r.modes[before, i] == qf.Mode.UNSAFE), f"{name} UNSAFE before it"
    i3 = r.robots.index("R3")
    k0, k1 = _index(r, STOP[0]), _index(r, STOP[1])
    # the stopped robot does not move
    assert np.all(r.positions[k0:k1 + 1, i3] == r.positions[k0, i3])


def test_team_waits_in_last_second_of_stop(paper_run: qf.SimResult) -> None:
    r = paper_run
    k21, k22 = _index(r, 21.0), _index(r, 22.0)
    disp = np.linalg.norm(r.positions[k22] - r.positions[k21], axis=1)
    for name in ("R1", "R2"):
        i = r.robots.index(name)
        assert disp[i] < 0.05, f"{name} moved {disp[i]:.4f} m between t = 21 s and 22 s"


def test_lead_reaches_goal_and_team_its_formation_after_resume(paper_run: qf.SimResult) -> None:
    r = paper_run
    assert r.t[-1] == pytest.approx(45.0)
    err = np.linalg.norm(r.positions[-1] - r.setpoints()[-1], axis=1)
    assert err[r.lead] < 0.01, f"lead {err[r.lead]:.5f} m from its goal"
    for i, name in enumerate(r.robots):
        assert err[i] < 0.01, f"{name} {err[i]:.5f} m from its set-point at t = 45 s"
    # and the constraints hold again once R3 has resumed and the team caught up
    late = r.t >= 30.0
    assert np.all(r.constraint_values[late] < 0)
    # back to CRITICAL and then SAFE (§VI): every robot ends SAFE
    assert np.all(r.modes[-1] == qf.Mode.SAFE)


def test_paper_run_obeys_the_law(paper_run: qf.SimResult, law_checker) -> None:
    report = law_checker(paper_run, gain=1.0)
    # the run exercises all three laws, else the check proves little
    assert all(report.robot_steps[m] > 0 for m in ("SAFE", "CRITICAL", "UNSAFE"))


def test_paper_run_with_feedforward_obeys_the_law(law_checker) -> None:
    """Eq. 6 with the feedforward term: ∇φ·u <= 0 at every CRITICAL sample.

    Eq. 6 without it (the bound on ‖∇φ‖² alone) gives ∇φ·u > 0 on CRITICAL samples
    of this run, where the lead's estimated velocity points along ∇φ of R2.
    """
    r = qf.simulate(qf.scenarios.paper_line(), qf.ClosedFormSwitching(gain=1.0,
                                                                       feedforward=True))
    report = law_checker(r, gain=1.0)
    assert all(report.robot_steps[m] > 0 for m in ("SAFE", "CRITICAL", "UNSAFE"))
    assert report.max_descent <= 0
    # the samples that matter exist: CRITICAL with ∇φ·f > 0, where eq. 6 alone is too loose
    q = r.positions
    f = np.zeros_like(q)
    f[1:] = (q[1:, r.leader] - q[:-1, r.leader]) / r.dt
    f[:, r.lead] = 0.0
    gphi = q - q[:, r.leader] - r.offset
    push = np.einsum("tij,tij->ti", gphi, f)
    crit = r.modes == qf.Mode.CRITICAL
    pushed = crit & (push > 0)
    # R2 (one constraint, R3 -> R2): ∇φ·u had α been eq. 6's bound on ‖∇φ‖² alone
    i, e = r.robots.index("R2"), r.constraint_labels.index("R3->R2")
    grad_g = 2.0 * (q[:, i] - q[:, r.source[e]])
    dot = np.einsum("tj,tj->t", gphi[:, i], grad_g)
    pp = np.einsum("tj,tj->t", gphi[:, i], gphi[:, i])
    old = np.where(dot < 0, np.minimum(1.0, 0.9 * pp / np.where(dot < 0, -dot, 1.0)), 1.0)
    rise = -pp + push[:, i] - old * dot
    broken = pushed[:, i] & (rise > 0)
    print(f"\nCRITICAL samples {crit.sum()}, with ∇φ·f > 0: {pushed.sum()}, where eq. 6 "
          f"alone gives ∇φ·u > 0: {broken.sum()} (up to {rise[broken].max():.4g} m²/s); "
          f"feedforward dropped: {r.info['feedforward_dropped'].sum()}")
    assert broken.any()


def test_fig1_with_stop_obeys_the_law(fig1_stop_run: qf.SimResult, law_checker) -> None:
    r = fig1_stop_run
    report = law_checker(r, gain=1.0)
    assert all(report.robot_steps[m] > 0 for m in ("SAFE", "CRITICAL", "UNSAFE"))
    assert r.edge_distances().max() < BLIND
    err = np.linalg.norm(r.positions[-1] - r.setpoints()[-1], axis=1)
    assert np.all(err < 0.01), f"final errors {err}"


def test_fig1_scenario_is_the_papers() -> None:
    s = qf.scenarios.paper_fig1()
    assert s.formation.lead == "R3"
    leaders = {b: a for a, b, _ in s.formation.edges}
    assert leaders["R1"] == "R3" and leaders["R2"] == "R1" and leaders["R4"] == "R1"
    edges = {(c.source, c.target) for c in s.constraints}
    # R3 keeps R1 and R5; R2 <-> R4; R5 keeps R4 (Fig. 1b)
    assert edges == {("R1", "R3"), ("R5", "R3"), ("R4", "R2"), ("R2", "R4"), ("R4", "R5")}
    # condition (1) strictly: every set-point in the safe region
    sp = s.formation.setpoints()
    for c in s.constraints:
        d = np.linalg.norm(sp[c.target] - sp[c.source])
        assert d < c.critical_radius
