import math
import warnings

import numpy as np
import pytest

import qpformation as qf
from qpformation.analysis import metrics
from qpformation.experiment import load_experiment


def lone_lead(distance=1.0, max_speed=0.2, dt=0.05, duration=10.0):
    formation = qf.FormationGraph(lead="L", goal=(distance, 0.0), edges=())
    return qf.Scenario(formation=formation, constraints=qf.ConstraintGraph(()),
                       initial={"L": (0.0, 0.0)}, robot=qf.SingleIntegrator(max_speed),
                       duration=duration, dt=dt)


def test_lead_time_to_goal_matches_the_closed_form_trajectory():
    # saturated at 0.2 m/s until d = v/k = 0.2 m (t = 4 s), then d <- d (1 - k dt) per step
    res = qf.simulate(lone_lead(), qf.ClosedFormSwitching(gain=1.0))
    s = metrics.summary(res)
    j = math.ceil(math.log(0.01 / 0.2) / math.log(1 - 0.05))
    assert s["lead_time_to_goal"] == pytest.approx(4.0 + j * 0.05)
    d_final = 0.2 * 0.95 ** (len(res.t) - 1 - 80)
    assert s["lead_goal_distance"] == pytest.approx(d_final, rel=1e-9)
    assert s["path_length"] == pytest.approx(1.0 - d_final, rel=1e-9)
    assert s["mode_switches"] == 0 and s["entered_unsafe"] == 0
    assert s["time_safe"] == pytest.approx(10.0)


def test_paper_summary_agrees_with_direct_array_computations():
    res = qf.simulate(qf.scenarios.paper_line(), qf.ClosedFormSwitching(gain=1.0))
    s = metrics.summary(res)
    d = np.linalg.norm(res.positions[:, [1, 2]] - res.positions[:, [0, 1]], axis=-1)
    assert s["max_distance"] == pytest.approx(d.max())
    assert s["max_distance[R2->R1]"] == pytest.approx(d[:, 0].max())
    assert s["max_g"] == pytest.approx((d**2 - 1.6**2).max())
    held = res.modes[:-1]
    for k, r in enumerate(res.robots):
        assert s[f"mode_switches[{r}]"] == sum(
            int(a != b) for a, b in zip(res.modes[:-1, k], res.modes[1:, k]))
        total = s[f"time_safe[{r}]"] + s[f"time_critical[{r}]"] + s[f"time_unsafe[{r}]"]
        assert total == pytest.approx(45.0)
        assert s[f"time_unsafe[{r}]"] == pytest.approx(np.sum(held[:, k] == 2) * 0.05)
    assert s["unsafe_steps"] == int(np.sum(res.constraint_values >= 0))
    v = res.velocities[:-1]
    assert s["control_effort"] == pytest.approx(np.sum(v**2) * 0.05)
    assert s["formation_error[R3]"] == pytest.approx(
        np.linalg.norm(res.positions[-1, 2] - res.positions[-1, 1] - (0.0, -1.0)))


def test_chattering_rate_counts_switches_while_some_robot_is_not_safe():
    res = qf.simulate(qf.scenarios.paper_line(), qf.ClosedFormSwitching(gain=1.0))
    s = metrics.summary(res)
    busy = (res.modes != 0).any(axis=1)
    assert s["chattering_rate"] > 0
    assert s["chattering_rate"] * np.sum(busy[:-1]) * 0.05 <= s["mode_switches"] + 1e-9


def test_alpha_bounds_by_hand_on_one_critical_sample():
    res = qf.simulate(qf.scenarios.paper_line(duration=25.0), qf.ClosedFormSwitching())
    k, i = map(int, np.argwhere(res.modes == qf.Mode.CRITICAL)[0])
    q = res.positions[k]
    grad_phi = q[i] - res.setpoints()[k, i]
    e = list(res.target).index(i)                    # the one constraint on robot i
    grad_g = 2.0 * (q[i] - q[res.source[e]])
    dot = grad_phi @ grad_g
    expected = grad_phi @ grad_phi / -dot if dot < 0 else np.inf
    got = metrics.alpha_bounds(res, qf.scenarios.paper_line(duration=25.0))[k, i]
    assert got == pytest.approx(expected)


def test_the_price_of_safety_is_the_controllers_own_deviation_in_a_world() -> None:
    """In a world the lead follows the navigation function; the metric takes the laws' ∇φ."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.QPFormationWarning)
        sc = load_experiment("corridor").scenario(0).replace(duration=40.0)
    res = qf.simulate(sc, qf.QPSafetyFilter(safety="sampled"))
    price = qf.metrics.price_of_safety(res)
    own = res.info["deviation"].sum(axis=1)
    assert price.max() > 1e-3                            # the filter does deviate here
    np.testing.assert_allclose(price, own, rtol=1e-12, atol=1e-15)
    # and the lead's ∇φ is the navigation function's, not q − q_goal
    grad = res.potential_gradients()[:, res.lead]
    quad = res.positions[:, res.lead] - res.goal
    assert np.abs(grad - quad).max() > 1e-3
