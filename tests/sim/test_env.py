"""FormationEnv: the simulator stepped by the caller, equal to simulate; bad input named."""

from __future__ import annotations

import numpy as np
import pytest
from support.runs import CONTROLLERS, assert_same, noisy, tree

import qpformation as qf


def _run_env(scenario, controller, seed=0, policy=None):
    env = qf.FormationEnv(scenario, controller, seed=seed)
    views = env.reset()
    while not env.done:
        views, info = env.step(None if policy is None else policy(views))
    return env


def _paper(duration=4.0, **kw):
    return qf.scenarios.paper_line(stop_start=1.0, stop_duration=1.5, duration=duration, **kw)


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_stepping_with_none_to_the_end_is_simulate(name):
    for k, sc in enumerate([_paper(), tree(1, 7, 2.0), tree(2, 6, 1.5, sensing=noisy(2))]):
        env = _run_env(sc, CONTROLLERS[name](), seed=k)
        assert_same(env.result(), qf.simulate(sc, CONTROLLERS[name](), seed=k))


def test_the_run_so_far_is_the_start_of_simulate():
    sc = tree(4, 8, 2.0, sensing=noisy(4))
    full = qf.simulate(sc, qf.QPSafetyFilter(safety="sampled"), seed=3)
    env = qf.FormationEnv(sc, qf.QPSafetyFilter(safety="sampled"), seed=3)
    env.reset()
    assert env.result().positions.shape == (0, sc.network.n, 2)
    for _ in range(13):
        env.step()
    part = env.result()
    assert env.k == 13 and env.t == pytest.approx(13 * sc.dt)
    assert part.positions.shape[0] == 13
    np.testing.assert_array_equal(part.positions, full.positions[:13])
    np.testing.assert_array_equal(part.commands, full.commands[:13])
    np.testing.assert_array_equal(part.constraint_values, full.constraint_values[:13])
    np.testing.assert_array_equal(env.positions, full.positions[13])


def test_a_reset_restarts_cleanly():
    sc = tree(6, 6, 2.0, sensing=noisy(0))
    c = qf.QPSafetyFilter(safety="sampled")
    env = qf.FormationEnv(sc, c, seed=5)
    first = env.reset()
    for _ in range(17):
        env.step(np.ones((sc.network.n, 2)) * 0.1)
    again = env.reset()
    np.testing.assert_array_equal(first.leader, again.leader)
    while not env.done:
        env.step()
    assert_same(env.result(), qf.simulate(sc, c, seed=5))
    env.reset(seed=6)
    while not env.done:
        env.step()
    assert_same(env.result(), qf.simulate(sc, c, seed=6))


def test_commands_without_a_controller_are_applied_as_they_are():
    sc = _paper(duration=1.0)
    n = sc.network.n
    u = np.array([[0.1, 0.05], [-0.05, 0.1], [0.0, -0.1]])       # below the 0.2 m/s limit
    env = qf.FormationEnv(sc)
    env.reset()
    q0 = env.positions
    _, info = env.step(u)
    np.testing.assert_allclose(info["positions"], q0 + sc.dt * u, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(info["output"].u, u)
    while not env.done:
        env.step(dict(zip(env.robots, u)))
    res = env.result()
    assert res.controller == "commands"
    np.testing.assert_array_equal(res.commands[:-1], np.broadcast_to(u, (sc.steps, n, 2)))
    np.testing.assert_array_equal(res.commands[-1], 0.0)          # never applied
    np.testing.assert_allclose(res.positions[-1], q0 + sc.duration * u, atol=1e-12)


def test_commands_are_the_filters_nominal_for_the_step():
    """Stepping with a policy's commands == the filter with that policy as its nominal."""
    sc = tree(3, 7, 6.0)

    def policy(views):
        # straight away from the leader at full speed (the lead: east)
        d = views.own - views.leader
        norm = np.linalg.norm(d, axis=1, keepdims=True)
        u = np.where(norm > 0, 0.2 * d / np.where(norm > 0, norm, 1.0), [0.2, 0.0])
        return u

    for safety in ("paper", "sampled"):
        env = _run_env(sc, qf.QPSafetyFilter(safety=safety), policy=policy)
        ref = qf.simulate(sc, qf.QPSafetyFilter(safety=safety,
                                                nominal=lambda v, t: policy(v)))
        a = env.result()
        # every sample but the last, where the env records the filter's own nominal
        for name in ("positions", "commands", "modes", "constraint_values"):
            np.testing.assert_array_equal(getattr(a, name)[:-1], getattr(ref, name)[:-1])
        np.testing.assert_array_equal(a.positions[-1], ref.positions[-1])
        if safety == "sampled":
            assert a.constraint_values.max() <= 0.0
    # the same commands unfiltered break a constraint
    free = _run_env(sc, None, policy=policy).result()
    assert free.constraint_values.max() > 0.0


def test_faults_act_as_in_simulate():
    sc = _paper(duration=3.0)                      # R3 stopped from 1 s for 1.5 s
    env = qf.FormationEnv(sc)
    env.reset()
    u = np.full((3, 2), 0.1)
    while not env.done:
        _, info = env.step(u)
        k = round(info["t"] / sc.dt)
        stopped = 1.0 <= info["t"] < 2.5
        assert np.array_equal(info["velocity"][2], [0.0, 0.0]) == stopped, k
    assert env.result().speed_factor[:, 2].min() == 0.0


def test_bad_input_is_named():
    sc = _paper(duration=1.0)
    env = qf.FormationEnv(sc, qf.QPSafetyFilter())
    with pytest.raises(qf.InvalidInputError, match="reset"):
        env.step()
    env.reset()
    with pytest.raises(qf.InvalidInputError, match=r"shape \(3, 2\).*got \(2, 2\)"):
        env.step(np.zeros((2, 2)))
    with pytest.raises(qf.errors.InvalidTypeError, match="numbers"):
        env.step([["a", "b"]] * 3)
    with pytest.raises(qf.InvalidInputError, match="unknown robot 'R9'"):
        env.step({"R1": (0, 0), "R2": (0, 0), "R3": (0, 0), "R9": (0, 0)})
    with pytest.raises(qf.InvalidInputError, match="none for robot 'R3'"):
        env.step({"R1": (0, 0), "R2": (0, 0)})
    with pytest.raises(qf.InvalidInputError, match=r"robot 'R2' must have shape \(2,\)"):
        env.step({"R1": (0, 0), "R2": (0, 0, 0), "R3": (0, 0)})
    for _ in range(4):
        env.step()
    bad = np.zeros((3, 2))
    bad[1, 0] = np.nan
    with pytest.raises(qf.errors.NonFiniteError, match="robot 'R2' at t = 0.2 s") as exc:
        env.step(bad)
    assert exc.value.robot == "R2" and exc.value.t == pytest.approx(0.2)
    bad[1, 0] = np.inf
    with pytest.raises(qf.errors.NonFiniteError, match="'R2'"):
        env.step(bad)
    assert env.k == 4                              # a refused step does not advance
    while not env.done:
        env.step()
    with pytest.raises(qf.errors.RunEndedError, match="ended at t = 1 s after 20 steps"):
        env.step()
    env = qf.FormationEnv(sc)
    env.reset()
    with pytest.raises(qf.InvalidInputError, match="no controller"):
        env.step()
    env = qf.FormationEnv(sc, qf.ClosedFormSwitching())
    env.reset()
    with pytest.raises(qf.InvalidInputError,
                       match="'closed-form' \\(ClosedFormSwitching\\) takes no nominal"):
        env.step(np.zeros((3, 2)))
    with pytest.raises(qf.errors.InvalidTypeError):
        qf.FormationEnv("paper")
    with pytest.raises(qf.errors.InvalidTypeError):
        qf.FormationEnv(sc, controller="closed-form")
    with pytest.raises(qf.errors.InvalidTypeError):
        qf.FormationEnv(sc, seed=1.5)


def test_the_filters_override_is_checked():
    sc = _paper(duration=1.0)
    q = sc.initial_positions()
    f = qf.QPSafetyFilter()
    f.reset(sc.network, sc.dt)
    views = qf.controllers.perfect_views(sc.network, q)
    with pytest.raises(qf.InvalidInputError, match=r"shape \(3, 2\)"):
        f.compute(sc.network, views, nominal=np.zeros(3))
    with pytest.raises(qf.InvalidInputError, match="robot 'R1' is not finite"):
        f.compute(sc.network, views, nominal=np.full((3, 2), np.nan))
    u = np.full((3, 2), 0.05)
    out = f.compute(sc.network, views, nominal=u)
    ref = qf.QPSafetyFilter(nominal=lambda v, t: u)
    ref.reset(sc.network, sc.dt)
    np.testing.assert_array_equal(out.u, ref.compute(sc.network, views).u)
