"""The vector environment: equal to M separate environments, autoreset, spaces, bad input."""

from __future__ import annotations

import warnings

import matplotlib
import numpy as np
import pytest

import qpformation as qf

pytest.importorskip("gymnasium", reason="the 'envs' extra is not installed")

import gymnasium as gym  # noqa: E402
from support.runs import noisy, tree  # noqa: E402

from qpformation.envs import FormationGymEnv, FormationVectorEnv, make  # noqa: E402

matplotlib.use("Agg")


def _line(**kw):
    kw = {"stop_start": 0.5, "stop_duration": 1.0, "duration": 2.0, "goal": (0.0, 0.3), **kw}
    return qf.scenarios.paper_line(**kw)


def _actions(rng, M, n):
    a = rng.uniform(-0.2, 0.2, (M, n, 2))
    a[:, 0] = [0.0, 0.2]                          # the leads head north: some reach the goal
    a[::2] *= 0.5
    return a


def _same(vec, sync, steps, rng):
    """Step both with the same actions; every output equal, bit for bit."""
    M, n = vec.num_envs, vec.n
    o1, i1 = vec.reset(seed=3)
    o2, i2 = sync.reset(seed=3)
    np.testing.assert_array_equal(o1, o2)
    np.testing.assert_array_equal(i1["sensing_seed"], i2["sensing_seed"])
    ends = 0
    for _ in range(steps):
        a = _actions(rng, M, n)
        r1, r2 = vec.step(a), sync.step(a)
        for x, y in zip(r1[:4], r2[:4]):
            np.testing.assert_array_equal(x, y)
        for key in ("cost", "constraint_values", "t"):
            np.testing.assert_array_equal(r1[4][key], r2[4][key])
        ends += int(r1[2].sum() + r1[3].sum())
    return ends


@pytest.mark.parametrize("shield", ["sampled", None])
@pytest.mark.parametrize("sensing", [None, "noisy"])
def test_it_equals_m_separate_environments_through_autoresets(shield, sensing):
    sc = _line(sensing=None if sensing is None else noisy(2))
    M = 4
    vec = FormationVectorEnv(M, sc, shield)
    sync = gym.vector.SyncVectorEnv([lambda: FormationGymEnv(sc, shield) for _ in range(M)])
    assert vec.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"]
    assert _same(vec, sync, 100, np.random.default_rng(0)) >= 2 * M


def test_different_scenarios_each_equal_their_own_environment():
    scs = [_line(), _line(goal=(0.5, 0.5)), _line(stop_robot="R2", duration=1.5),
           _line(sensing=noisy(1))]
    vec = FormationVectorEnv(None, scenarios=scs, shield="sampled")
    sync = gym.vector.SyncVectorEnv([lambda sc=sc: FormationGymEnv(sc, "sampled")
                                     for sc in scs], observation_mode="different")
    assert _same(vec, sync, 80, np.random.default_rng(1)) > 0
    trees = [tree(k, 6, 1.0) for k in (1, 3, 5)]      # a fault that touches sensing too
    K = max(FormationGymEnv(sc, None).task.K for sc in trees)
    vec = FormationVectorEnv(None, scenarios=trees, shield=None)
    assert vec.single_observation_space.shape == (6, 6 + 3 * K)
    obs, _ = vec.reset(seed=0)
    for _ in range(30):
        obs, *_ = vec.step(_actions(np.random.default_rng(2), 3, 6))
        assert vec.observation_space.contains(obs)


def test_autoreset_is_gymnasiums_next_step_mode():
    sc = _line(duration=0.5)                           # 10 steps
    vec = FormationVectorEnv(2, sc, "sampled")
    first, _ = vec.reset(seed=0)
    a = np.zeros((2, 3, 2))
    for k in range(10):
        obs, rew, term, trunc, info = vec.step(a)
        assert not term.any() and trunc.all() == (k == 9)
    assert "sensing_seed" not in info
    obs, rew, term, trunc, info = vec.step(np.full((2, 3, 2), 0.2))   # ignored: a reset
    np.testing.assert_array_equal(obs, first)
    assert (rew == 0).all() and not term.any() and not trunc.any()
    assert info["_sensing_seed"].all() and not info["_command"].any()
    np.testing.assert_array_equal(info["t"], [0.0, 0.0])
    obs, rew, term, trunc, info = vec.step(a)
    assert info["_command"].all() and "sensing_seed" not in info
    np.testing.assert_allclose(info["t"], [sc.dt, sc.dt])


def test_spaces_and_make():
    sc = _line()
    vec = make("formation-vector-v0", num_envs=5, scenario=sc, shield=None)
    one = FormationGymEnv(sc, None)
    assert vec.single_observation_space == one.observation_space
    assert vec.single_action_space == one.action_space
    assert vec.observation_space.shape == (5, 3, one.task.size)
    assert vec.action_space.shape == (5, 3, 2)
    obs, _ = vec.reset(seed=0)
    vec.action_space.seed(0)
    for _ in range(50):
        assert vec.observation_space.contains(obs)
        obs, *_ = vec.step(vec.action_space.sample())
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        made = gym.make_vec("qpformation/Formation-v0", num_envs=3, scenario="paper_line")
        assert isinstance(made.unwrapped, FormationVectorEnv) and made.num_envs == 3
        sync = gym.make_vec("qpformation/Formation-v0", num_envs=2, scenario="paper_line",
                            vectorization_mode="sync")
        assert isinstance(sync.unwrapped, gym.vector.SyncVectorEnv)


def test_render_gives_one_frame_per_environment():
    vec = FormationVectorEnv(3, _line(), "sampled", render_mode="rgb_array")
    with pytest.raises(qf.errors.ResetNeededError):
        vec.render()
    vec.reset()
    frames = vec.render()
    assert len(frames) == 3 and all(f.shape == (480, 480, 3) for f in frames)
    vec.step(np.tile([0.0, 0.2], (3, 3, 1)) * [[[1]], [[0]], [[1]]])
    frames = vec.render()
    assert not np.array_equal(frames[0], frames[1])
    np.testing.assert_array_equal(frames[0], frames[2])
    vec.close()
    assert vec.closed and FormationVectorEnv(2, _line()).render() is None


def test_bad_input_is_named():
    sc = _line()
    with pytest.raises(qf.InvalidInputError, match="num_envs"):
        FormationVectorEnv(0, sc)
    with pytest.raises(qf.InvalidInputError, match="render_mode 'human' is not offered"):
        FormationVectorEnv(2, sc, render_mode="human")
    with pytest.raises(qf.InvalidInputError, match="unknown scenario id 'lines'"):
        FormationVectorEnv(2, "lines")
    with pytest.raises(qf.errors.BatchError, match=r"scenarios\[1\] has 4 robots"):
        FormationVectorEnv(None, scenarios=[sc, _line(n=4)])
    with pytest.raises(qf.errors.BatchError, match="control period"):
        FormationVectorEnv(None, scenarios=[sc, sc.replace(dt=0.1)])
    with pytest.raises(qf.InvalidInputError, match="num_envs = 3 but 2"):
        FormationVectorEnv(3, scenarios=[sc, sc])
    with pytest.raises(qf.errors.InvalidTypeError, match=r"scenarios\[1\]"):
        FormationVectorEnv(None, scenarios=[sc, "paper_line"])
    vec = FormationVectorEnv(3, sc)
    with pytest.raises(qf.errors.ResetNeededError, match="reset"):
        vec.step(np.zeros((3, 3, 2)))
    with pytest.raises(qf.InvalidInputError, match="2 seeds for 3"):
        vec.reset(seed=[1, 2])
    with pytest.raises(qf.InvalidInputError, match="no options"):
        vec.reset(options={"x": 1})
    vec.reset()
    with pytest.raises(qf.InvalidInputError, match=r"shape \(3, 3, 2\).*got \(3, 2\)"):
        vec.step(np.zeros((3, 2)))
    with pytest.raises(qf.errors.InvalidTypeError, match="real numbers"):
        vec.step(np.zeros((3, 3, 2), dtype=complex))
    u = np.zeros((3, 3, 2))
    u[2, 1, 0] = np.inf
    with pytest.raises(qf.errors.NonFiniteError, match="robot '2/R2'"):
        vec.step(u)
    assert (vec.stepper.k == 0).all()              # a refused step does not advance
