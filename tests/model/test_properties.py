"""Property tests over random tree formations (paper §III–V).

Random trees of 3–20 robots with a range constraint on every tree edge in both
directions, set-points strictly inside the safe region (offset length ``s`` below
the critical radius ``r_c``) and a steady lag ``γ = v_max / k`` (§III, after eq. 2)
smaller than every edge's margin ``r_c − s``. Started at their set-points and
driven to a distant goal:

- no robot ever leaves SAFE (the distance of an edge stays below ``s + γ < r_c``);
- once the lead has arrived (within 1 cm of its goal), every formation error falls
  under 1 cm and stays there;
- at every step ``∇φ·u ≤ 0`` and the law is eqs. 3–6 (the shared checker).
"""

from __future__ import annotations

import warnings

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import qpformation as qf
from qpformation.controllers import control_step

RADIUS, CRITICAL = 1.6, 1.3
TOL = 0.01          # [m]
GOAL_DISTANCE = 4.0  # [m]


@st.composite
def tree_runs(draw: st.DrawFn) -> tuple[qf.Scenario, float]:
    """A random tree scenario and a gain that satisfy the margin hypothesis."""
    n = draw(st.integers(3, 20), label="n")
    seed = draw(st.integers(0, 2**31 - 1), label="seed")
    spacing = draw(st.floats(0.5, 1.2), label="spacing")
    gain = draw(st.floats(0.5, 3.0), label="gain")
    ratio = draw(st.floats(0.2, 0.95), label="lag / margin")
    margin = CRITICAL - spacing
    max_speed = ratio * gain * margin                 # γ = v_max / k = ratio · margin
    # travel, then about 20 time constants per level of the tree to settle
    duration = GOAL_DISTANCE / max_speed + 20.0 * np.log2(n + 1) / gain
    scenario = qf.scenarios.random_tree(
        n, seed=seed, spacing=spacing, radius=RADIUS, critical_radius=CRITICAL,
        both_directions=True, goal_distance=GOAL_DISTANCE, max_speed=max_speed,
        duration=float(np.ceil(duration)), dt=0.05)
    return scenario, gain


def formation_errors(result: qf.SimResult) -> np.ndarray:
    """Distance of every robot to its set-point (T, n) [m] (the lead: to its goal)."""
    return np.asarray(np.linalg.norm(result.positions - result.setpoints(), axis=-1))


@settings(max_examples=25)
@given(case=tree_runs())
def test_random_tree_stays_safe_and_converges(case: tuple[qf.Scenario, float],
                                              law_checker) -> None:
    scenario, gain = case
    net = scenario.network
    # the hypothesis of the property, checked on the scenario itself
    lengths = np.linalg.norm(net.offset[~net.is_lead], axis=1)
    lag = scenario.robot.max_speed / gain
    assert np.all(lag < CRITICAL - lengths)
    assert net.m == 2 * (net.n - 1)
    assert set(zip(net.source.tolist(), net.target.tolist())) == {
        p for i in range(net.n) if not net.is_lead[i]
        for p in ((i, int(net.leader[i])), (int(net.leader[i]), i))}

    result = qf.simulate(scenario, qf.ClosedFormSwitching(gain=gain))
    unsafe_or_critical = result.modes != qf.Mode.SAFE
    assert not unsafe_or_critical.any(), (
        f"robots {sorted({result.robots[i] for i in np.nonzero(unsafe_or_critical)[1]})} "
        f"left SAFE; largest edge distance {result.edge_distances().max():.4f} m")
    law_checker(result, gain=gain)

    err = formation_errors(result)
    lead_err = err[:, result.lead]
    arrived = np.flatnonzero(lead_err < TOL)
    assert len(arrived), f"lead still {lead_err[-1]:.4f} m from its goal at t = {result.t[-1]}"
    ka = arrived[0]
    followers = np.ones(result.modes.shape[1], dtype=bool)
    followers[result.lead] = False
    worst = err[ka:, followers].max(axis=1)
    settled = np.flatnonzero(worst < TOL)
    assert len(settled), f"formation error still {worst[-1]:.4f} m at t = {result.t[-1]}"
    ks = settled[0]
    assert np.all(worst[ks:] < TOL), "a formation error rose above 1 cm again"
    assert np.all(lead_err[ka:] < TOL)


@st.composite
def disordered_trees(draw: st.DrawFn) -> tuple[qf.Scenario, float, np.ndarray]:
    """A random tree started off its set-points (jittered), where CRITICAL and UNSAFE occur."""
    n = draw(st.integers(3, 20), label="n")
    seed = draw(st.integers(0, 2**31 - 1), label="seed")
    gain = draw(st.floats(0.5, 3.0), label="gain")
    jitter = draw(st.floats(0.1, 0.6), label="jitter")
    with warnings.catch_warnings():
        # allowed (eq. 4 brings it back)
        warnings.simplefilter("ignore", qf.errors.UnsafeStartWarning)
        scenario = qf.scenarios.random_tree(n, seed=seed, both_directions=True, jitter=jitter,
                                            duration=1.0, dt=0.05)
    rng = np.random.default_rng(seed)
    return scenario, gain, rng.uniform(-1.0, 1.0, size=(n, 2))


@settings(max_examples=60)
@given(case=disordered_trees())
def test_law_holds_from_disordered_starts(case: tuple[qf.Scenario, float, np.ndarray],
                                          law_checker) -> None:
    scenario, gain, _ = case
    result = qf.simulate(scenario, qf.ClosedFormSwitching(gain=gain))
    law_checker(result, gain=gain)


@settings(max_examples=40)
@given(case=disordered_trees())
def test_law_with_feedforward_holds_from_disordered_starts(
        case: tuple[qf.Scenario, float, np.ndarray], law_checker) -> None:
    """Eq. 6 with the feedforward term keeps ∇φ·u <= 0 at every CRITICAL sample."""
    scenario, gain, _ = case
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.errors.UnsafeStartWarning)
        scenario = scenario.replace(duration=3.0)
    result = qf.simulate(scenario, qf.ClosedFormSwitching(gain=gain, feedforward=True))
    law_checker(result, gain=gain)


@settings(max_examples=60)
@given(case=disordered_trees())
def test_command_depends_on_the_local_view_only(case: tuple[qf.Scenario, float, np.ndarray]
                                                ) -> None:
    scenario, gain, shift = case
    ctrl = qf.ClosedFormSwitching(gain=gain)
    q = scenario.initial_positions()
    base = control_step(scenario, ctrl, q)
    leader = {b: a for a, b, _ in scenario.formation.edges}
    for i, robot in enumerate(scenario.robots):
        view = {robot, leader.get(robot, robot)}
        view |= {c.source for c in scenario.constraints if c.target == robot}
        outside = [j for j, r in enumerate(scenario.robots) if r not in view]
        if not outside:
            continue
        q2 = q.copy()
        q2[outside] += shift[outside]                 # move everyone outside i's view
        moved = control_step(scenario, ctrl, q2)
        assert np.array_equal(base.u[i], moved.u[i]) and base.modes[i] == moved.modes[i], robot
