"""The PettingZoo environment: PettingZoo's own API test, spaces, shields, rewards."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

import qpformation as qf

pytest.importorskip("pettingzoo", reason="the 'envs' extra is not installed")
pytest.importorskip("gymnasium", reason="the 'envs' extra is not installed")

import matplotlib  # noqa: E402
from pettingzoo.test import parallel_api_test  # noqa: E402
from support.runs import tree  # noqa: E402

from qpformation.envs import default_reward, parallel_env  # noqa: E402

matplotlib.use("Agg")

# a car whose heading overshoots within a sub-step: no shield can guard it
OVERSHOOTING_CAR = qf.scenarios.paper_line(duration=1.0).replace(
    robot=qf.CarLike(reference_distance=0.02, max_speed=0.5, substep=0.2), dt=0.2)


def _paper(duration=3.0, **kw):
    return qf.scenarios.paper_line(stop_start=1.0, stop_duration=1.0, duration=duration, **kw)


def test_importing_qpformation_imports_neither_gymnasium_nor_pettingzoo():
    code = ("import sys, qpformation as qf; qf.FormationEnv; "
            "print(sorted(m for m in ('gymnasium', 'pettingzoo') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("shield", ["sampled", "paper", None])
def test_pettingzoos_parallel_api_test_passes(shield):
    with warnings.catch_warnings():
        warnings.simplefilter("error")             # its complaints are warnings
        parallel_api_test(parallel_env(tree(5, 6, 2.0), shield=shield), num_cycles=100)
        parallel_api_test(parallel_env(_paper(), shield=shield), num_cycles=1000)


def test_observations_lie_in_their_spaces_and_are_the_robots_views():
    sc = tree(2, 7, 1.0)
    env = parallel_env(sc, shield="sampled")
    obs, infos = env.reset(seed=0)
    net = sc.network
    k = max(int(np.sum(net.source == i) + np.sum(net.target == i)) for i in range(net.n))
    assert env.observation_space("R1").shape == (6 + 3 * k,)
    views = env.env.views
    for i, a in enumerate(env.agents):
        o = obs[a]
        assert env.observation_space(a).contains(o)
        np.testing.assert_array_equal(o[0:2], views.own[i])
        np.testing.assert_array_equal(o[4:6], views.leader[i])
        want = net.goal if i == net.lead else views.leader[i] + net.offset[i]
        np.testing.assert_allclose(o[2:4], want)
        edges = [e for e in range(net.m) if net.target[e] == i]
        for j, e in enumerate(edges):
            np.testing.assert_array_equal(o[6 + 3 * j:8 + 3 * j], views.source[e])
            assert o[8 + 3 * j] == 1.0
        used = len(edges) + int(np.sum(net.source == i))
        assert np.all(o[6 + 3 * used:] == 0.0)
    while env.agents:
        act = {a: env.action_space(a).sample() for a in env.agents}
        obs, rew, term, trunc, infos = env.step(act)
        for a in obs:
            assert env.observation_space(a).contains(obs[a])


def test_the_sampled_shield_keeps_every_constraint_under_random_actions():
    sc = tree(7, 8, 6.0, jitter=0.0)            # every constraint kept at the start
    counts = {}
    for shield in ("sampled", None):
        env = parallel_env(sc, shield=shield)
        env.reset()
        for a in env.possible_agents:
            env.action_space(a).seed(1)
        while env.agents:
            # every robot flees its leader at full speed, plus a random push
            views = env.env.views
            act = {}
            for i, a in enumerate(env.agents):
                d = views.own[i] - views.leader[i]
                u = 0.2 * d / max(float(np.linalg.norm(d)), 1e-9)
                act[a] = np.clip(u + 0.5 * env.action_space(a).sample(), -0.2, 0.2)
            env.step(act)
        res = env.result()
        assert res.constraint_values[0].max() <= 0.0
        assert res.t[-1] == pytest.approx(sc.duration)
        counts[shield] = int((res.constraint_values > 0).sum())
    assert counts["sampled"] == 0
    assert counts[None] > 0


def test_the_default_reward_is_progress_minus_formation_error():
    sc = _paper(duration=0.5)
    env = parallel_env(sc, shield=None)
    env.reset()
    net = sc.network
    before = env.env.positions
    _, rew, term, trunc, _ = env.step({"R1": (0.0, 0.2), "R2": (0.1, 0.0), "R3": (0.0, 0.0)})
    after = env.env.positions
    goal = net.goal
    progress = np.linalg.norm(before[0] - goal) - np.linalg.norm(after[0] - goal)
    assert progress == pytest.approx(0.2 * sc.dt)
    err = np.linalg.norm(after - after[net.leader] - net.offset, axis=1)
    assert rew["R1"] == pytest.approx(progress)
    assert rew["R2"] == pytest.approx(progress - sc.dt * err[1])
    assert rew["R3"] == pytest.approx(progress - sc.dt * err[2])
    np.testing.assert_allclose(default_reward(sc, before, after), list(rew.values()))
    assert not any(term.values()) and not any(trunc.values())


def test_termination_at_the_goal_and_truncation_at_the_duration():
    sc = qf.scenarios.paper_line(stop_robot=None, goal=(0.0, 0.5), duration=10.0)
    env = parallel_env(sc, shield="sampled", goal_tolerance=0.05)
    env.reset()
    steps = 0
    while env.agents:
        # the lead heads for its goal, the followers stand still
        lead = env.env.views.own[0]
        d = np.asarray(sc.network.goal) - lead
        u = 0.2 * d / max(float(np.linalg.norm(d)), 1e-9)
        act = {"R1": u, "R2": (0.0, 0.0), "R3": (0.0, 0.0)}
        obs, rew, term, trunc, infos = env.step(act)
        steps += 1
    assert all(term.values()) and not any(trunc.values())
    assert steps < sc.steps
    with pytest.raises(qf.errors.RunEndedError, match="reset"):
        env.step({})
    env = parallel_env(_paper(duration=0.5), shield=None)
    env.reset()
    for _ in range(10):
        _, _, term, trunc, _ = env.step({a: (0.0, 0.0) for a in env.agents})
    assert all(trunc.values()) and not any(term.values()) and env.agents == []


def test_bad_input_is_named():
    sc = _paper(duration=0.5)
    with pytest.raises(qf.InvalidInputError, match="shield"):
        parallel_env(sc, shield="exact")
    with pytest.raises(qf.InvalidInputError, match="reward"):
        parallel_env(sc, reward=3)
    with pytest.raises(qf.errors.InvalidTypeError):
        parallel_env("paper")
    env = parallel_env(sc, shield="sampled")
    with pytest.raises(qf.InvalidInputError, match="unknown agent 'R9'"):
        env.action_space("R9")
    env.reset()
    with pytest.raises(qf.InvalidInputError, match="unknown agent 'R9'"):
        env.step({"R9": (0.0, 0.0)})
    with pytest.raises(qf.InvalidInputError, match=r"robot 'R2' must have shape \(2,\)"):
        env.step({"R2": (0.0, 0.0, 0.0)})
    with pytest.raises(qf.errors.NonFiniteError, match="'R3'"):
        env.step({"R3": (np.nan, 0.0)})
    bad = parallel_env(sc, shield=None, reward=lambda s, b, a: np.zeros(2))
    bad.reset()
    with pytest.raises(qf.InvalidInputError, match=r"reward must return shape \(3,\)"):
        bad.step({})
    with pytest.raises(qf.InvalidInputError, match="more than twice its reference_distance"):
        parallel_env(OVERSHOOTING_CAR, shield="sampled").reset()


def test_spaces_are_bounded_and_observations_are_the_gymnasium_rows():
    sc = tree(3, 6, 1.0)
    env = parallel_env(sc, shield=None)
    team = qf.envs.FormationGymEnv(sc, shield=None)
    space = env.observation_space("R0")
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    obs, _ = env.reset()
    rows, _ = team.reset()
    for i, a in enumerate(env.possible_agents):
        np.testing.assert_array_equal(obs[a], rows[i])
    act = {a: np.full(2, 0.1) for a in env.agents}
    obs, *_ = env.step(act)
    rows = team.step(np.full((6, 2), 0.1))[0]
    for i, a in enumerate(env.possible_agents):
        np.testing.assert_array_equal(obs[a], rows[i])


def test_each_agents_cost_counts_the_violated_edges_it_is_one_of():
    sc = tree(7, 8, 6.0, jitter=0.0)
    env = parallel_env(sc, shield=None)
    env.reset()
    net = sc.network
    total = 0.0
    while env.agents:
        views = env.env.views
        d = views.own - views.leader
        norm = np.linalg.norm(d, axis=1, keepdims=True)
        u = np.where(norm > 0, 0.2 * d / np.where(norm > 0, norm, 1.0), [0.2, 0.0])
        _, _, _, _, infos = env.step(dict(zip(env.agents, u)))
        g = net.constraint_values(env.env.positions)
        for i, a in enumerate(net.robots):
            mine = (net.source == i) | (net.target == i)
            assert infos[a]["cost"] == float(np.sum(mine & (g > 0)))
        total += sum(info["cost"] for info in infos.values())
    assert total > 0


def test_render_modes_and_a_mode_not_offered():
    sc = _paper(duration=0.5)
    env = parallel_env(sc, shield="sampled", render_mode="rgb_array")
    assert env.metadata["render_modes"] == ["rgb_array", "human"]
    env.reset()
    first = env.render()
    assert first.shape == (480, 480, 3) and first.dtype == np.uint8
    env.step({"R1": (0.0, 0.2), "R2": (0.0, -0.2), "R3": (0.2, 0.0)})
    assert not np.array_equal(env.render(), first)
    env.close()
    env.close()
    human = parallel_env(sc, shield=None, render_mode="human")
    human.reset()
    human.step({})
    assert human.render() is None
    human.close()
    with pytest.raises(qf.InvalidInputError, match="render_mode 'ansi' is not offered"):
        parallel_env(sc, render_mode="ansi")
    assert parallel_env(sc).render() is None
    made = qf.envs.make("formation-parallel-v0", scenario="paper_line", shield=None)
    assert made.possible_agents == ["R1", "R2", "R3"]
