"""The Gymnasium environment: Gymnasium's checker, spaces, reward, cost, ends, seeding, render."""

from __future__ import annotations

import warnings

import matplotlib
import numpy as np
import pytest

import qpformation as qf

pytest.importorskip("gymnasium", reason="the 'envs' extra is not installed")

import gymnasium as gym  # noqa: E402
from gymnasium.utils.env_checker import check_env  # noqa: E402
from support.runs import noisy, tree  # noqa: E402

from qpformation.envs import FormationGymEnv, default_reward, make  # noqa: E402

matplotlib.use("Agg")

# a car whose heading overshoots within a sub-step: no shield can guard it
OVERSHOOTING_CAR = qf.scenarios.paper_line(duration=1.0).replace(
    robot=qf.CarLike(reference_distance=0.02, max_speed=0.5, substep=0.2), dt=0.2)


def _line(duration=3.0, **kw):
    return qf.scenarios.paper_line(stop_start=1.0, stop_duration=1.0, duration=duration, **kw)


def _flee(env):
    """Every robot straight away from its leader at full speed (the lead: north)."""
    views = env.stepper.views
    d = views.own - views.leader
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    return np.where(norm > 0, 0.2 * d / np.where(norm > 0, norm, 1.0), [0.0, 0.2])


@pytest.mark.parametrize("shield", ["sampled", "paper", None])
def test_gymnasiums_checker_passes_for_every_render_mode(shield):
    with warnings.catch_warnings():
        warnings.simplefilter("error")            # its complaints are warnings
        env = gym.make("qpformation/Formation-v0", scenario="paper_line", shield=shield,
                       scenario_options={"duration": 2.0}, render_mode="rgb_array")
        check_env(env.unwrapped)                  # with a spec: "human" is checked too
        env.close()
        check_env(gym.make("qpformation/Formation-v0", scenario=tree(3, 6, 1.0),
                           shield=shield).unwrapped, skip_render_check=True)


def test_every_way_of_making_it_gives_the_same_environment():
    made = [make("formation-v0", scenario="paper_line", shield=None),
            gym.make("qpformation/Formation-v0", scenario="paper_line", shield=None).unwrapped,
            gym.make("qpformation.envs:qpformation/Formation-v0", scenario="paper_line",
                     shield=None).unwrapped,
            qf.envs.FormationGymEnv(qf.scenarios.paper_line(), shield=None)]
    first = made[0].reset(seed=1)[0]
    for env in made:
        assert type(env) is FormationGymEnv and env.shield is None
        np.testing.assert_array_equal(env.reset(seed=1)[0], first)
    env = make("formation-v0", scenario="random_tree", scenario_options={"n": 5, "seed": 2})
    assert env.scenario.network.n == 5
    assert env.observation_space.shape == (5, 6 + 3 * env.task.K) and env.task.K >= 1


def test_the_spaces_are_bounded_and_hold_every_observation():
    sc = tree(2, 7, 1.5, sensing=noisy(1))
    for frame in ("world", "relative"):
        env = FormationGymEnv(sc, "sampled", frame=frame)
        net = sc.network
        K = env.task.K
        assert env.observation_space.shape == (net.n, 6 + 3 * K)
        assert env.action_space.shape == (net.n, 2)
        assert np.isfinite(env.observation_space.low).all()
        assert np.isfinite(env.observation_space.high).all()
        assert env.action_space.high.max() == net.max_speed
        obs, _ = env.reset(seed=0)
        env.action_space.seed(0)
        done = False
        while not done:
            assert env.observation_space.contains(obs)
            obs, _, term, trunc, _ = env.step(env.action_space.sample())
            done = term or trunc


def test_observations_are_the_robots_views_in_either_frame():
    sc = tree(4, 6, 1.0)
    world = FormationGymEnv(sc, None)
    rel = FormationGymEnv(sc, None, frame="relative")
    ow, _ = world.reset()
    orl, _ = rel.reset()
    views = world.stepper.views
    net = sc.network
    goal = np.asarray(net.goal)
    np.testing.assert_array_equal(ow[:, 0:2], views.own)
    np.testing.assert_allclose(orl[:, 0:2], views.own - goal)
    np.testing.assert_allclose(orl[:, 2:4], ow[:, 2:4] - ow[:, 0:2])
    np.testing.assert_allclose(orl[:, 4:6], ow[:, 4:6] - ow[:, 0:2])
    for j in range(world.task.K):
        present = ow[:, 8 + 3 * j] == 1.0
        np.testing.assert_array_equal(orl[:, 8 + 3 * j], ow[:, 8 + 3 * j])
        np.testing.assert_allclose(orl[present, 6 + 3 * j:8 + 3 * j],
                                   ow[present, 6 + 3 * j:8 + 3 * j] - ow[present, 0:2])
        assert np.all(orl[~present, 6 + 3 * j:8 + 3 * j] == 0.0)


def test_reward_is_the_agents_mean_and_cost_counts_the_violations():
    sc = tree(7, 8, 6.0, jitter=0.0)             # every constraint kept at the start
    costs = {}
    for shield in ("sampled", None):
        env = FormationGymEnv(sc, shield)
        env.reset(seed=0)
        total, steps, done = 0.0, 0, False
        while not done:
            before = env.stepper.positions
            _, reward, term, trunc, info = env.step(_flee(env))
            after = env.stepper.positions
            assert reward == pytest.approx(float(np.mean(default_reward(sc, before, after))),
                                           rel=1e-12, abs=1e-15)
            g = sc.network.constraint_values(after)
            np.testing.assert_array_equal(info["constraint_values"], g)
            assert info["cost"] == float(np.sum(g > 0))
            total += info["cost"]
            steps += 1
            done = term or trunc
        assert trunc and steps == sc.steps and info["t"] == pytest.approx(sc.duration)
        res = env.result()
        assert total == float(np.sum(res.constraint_values[1:] > 0))
        costs[shield] = total
    assert costs["sampled"] == 0.0 and costs[None] > 0.0


def test_the_shielded_commands_are_the_filters_on_the_policys_nominal():
    sc = tree(3, 7, 2.0)
    env = FormationGymEnv(sc, "sampled")
    env.reset()
    low = qf.FormationEnv(sc, qf.QPSafetyFilter(safety="sampled"))
    low.reset()
    while not low.done:
        u = _flee(env)
        _, _, _, _, info = env.step(u)
        _, out = low.step(u)
        np.testing.assert_array_equal(info["command"], out["output"].u)
        np.testing.assert_array_equal(info["modes"], out["output"].modes)
    np.testing.assert_array_equal(env.result().positions, low.result().positions)


def test_a_shield_of_ones_own_is_copied_and_used():
    sc = tree(5, 5, 1.0, sensing=qf.Sensing(noise_std=0.002))
    mine = qf.QPSafetyFilter(safety="sampled", margin=0.02, gamma=0.3)
    env = FormationGymEnv(sc, mine)
    assert env.stepper.controller is not mine
    assert env.stepper.controller.params() == mine.params()
    env.reset(seed=3)
    low = qf.FormationEnv(sc, qf.QPSafetyFilter(safety="sampled", margin=0.02, gamma=0.3),
                          seed=env.stepper.seed)
    low.reset()
    for _ in range(10):
        u = _flee(env)
        _, _, _, _, info = env.step(u)
        np.testing.assert_array_equal(info["command"], low.step(u)[1]["output"].u)


def test_termination_at_the_goal_then_a_step_is_refused_until_reset():
    sc = qf.scenarios.paper_line(stop_robot=None, goal=(0.0, 0.5), duration=10.0)
    env = FormationGymEnv(sc, "sampled", goal_tolerance=0.05)
    with pytest.raises(qf.errors.ResetNeededError, match="reset"):
        env.step(np.zeros((3, 2)))
    env.reset()
    steps, term = 0, False
    while not term:
        lead = env.stepper.views.own[0]
        d = np.asarray(sc.network.goal) - lead
        u = np.zeros((3, 2))
        u[0] = 0.2 * d / max(float(np.linalg.norm(d)), 1e-9)
        _, _, term, trunc, info = env.step(u)
        assert not trunc
        steps += 1
    assert steps < sc.steps and info["lead_to_goal"] <= 0.05
    with pytest.raises(qf.errors.RunEndedError, match="reset"):
        env.step(np.zeros((3, 2)))
    obs, info = env.reset()
    assert info["t"] == 0.0 and env.step(np.zeros((3, 2)))[2] is False


def test_seeding_repeats_an_episode_and_draws_the_next():
    sc = tree(5, 5, 1.0, sensing=noisy(5))
    env = FormationGymEnv(sc, "sampled")

    def episode(seed=None):
        obs, info = env.reset(seed=seed)
        trace = [obs]
        for _ in range(8):
            trace.append(env.step(np.full((5, 2), 0.05))[0])
        return info["sensing_seed"], np.array(trace)

    s1, a = episode(11)
    s2, b = episode()
    s3, c = episode(11)
    s4, d = episode()
    assert s1 == s3 and s2 == s4 and s1 != s2
    np.testing.assert_array_equal(a, c)
    np.testing.assert_array_equal(b, d)
    assert not np.array_equal(a, b)               # another sensing seed, other noise


def test_render_modes():
    sc = _line(duration=1.0)
    env = FormationGymEnv(sc, "sampled", render_mode="rgb_array")
    with pytest.raises(qf.errors.ResetNeededError):
        env.render()
    env.reset()
    first = env.render()
    assert first.shape == (480, 480, 3) and first.dtype == np.uint8
    for _ in range(10):
        env.step(np.tile([0.0, 0.2], (3, 1)))
    assert not np.array_equal(env.render(), first)
    env.close()
    env.close()
    human = FormationGymEnv(sc, None, render_mode="human")
    human.reset()
    assert human.step(np.zeros((3, 2)))[1] is not None and human.render() is None
    human.close()
    assert FormationGymEnv(sc).render() is None


def test_bad_input_is_named():
    sc = _line(duration=1.0)
    with pytest.raises(qf.InvalidInputError, match="render_mode 'ansi' is not offered"):
        FormationGymEnv(sc, render_mode="ansi")
    with pytest.raises(qf.InvalidInputError, match="unknown scenario id 'paper'"):
        make("formation-v0", scenario="paper")
    with pytest.raises(qf.InvalidInputError, match="unknown environment id"):
        make("formation-v9")
    with pytest.raises(qf.InvalidInputError, match="random_tree"):
        make("formation-v0", scenario="random_tree")           # n missing
    with pytest.raises(qf.InvalidInputError, match="scenario_options apply"):
        FormationGymEnv(sc, scenario_options={"n": 3})
    with pytest.raises(qf.errors.InvalidTypeError, match="scenario"):
        FormationGymEnv(3)
    with pytest.raises(qf.InvalidInputError, match="shield"):
        FormationGymEnv(sc, shield="exact")
    with pytest.raises(qf.InvalidInputError, match="shield"):
        FormationGymEnv(sc, shield=qf.ClosedFormSwitching())
    with pytest.raises(qf.InvalidInputError, match="frame"):
        FormationGymEnv(sc, frame="body")
    with pytest.raises(qf.InvalidInputError, match="reward"):
        FormationGymEnv(sc, reward=3)
    with pytest.raises(qf.InvalidInputError, match="more than twice its reference_distance"):
        FormationGymEnv(OVERSHOOTING_CAR, shield="sampled")
    env = FormationGymEnv(sc)
    with pytest.raises(qf.InvalidInputError, match="no options"):
        env.reset(options={"start": 1})
    env.reset()
    with pytest.raises(qf.InvalidInputError, match=r"shape \(3, 2\).*got \(6,\)"):
        env.step(np.zeros(6))
    for bad in (np.array([["a", "b"]] * 3), np.zeros((3, 2), dtype=complex),
                np.zeros((3, 2), dtype=bool), [[None, None]] * 3):
        with pytest.raises(qf.errors.InvalidTypeError, match="real numbers"):
            env.step(bad)
    u = np.zeros((3, 2))
    u[2, 1] = np.nan
    with pytest.raises(qf.errors.NonFiniteError, match="robot 'R3' at t = 0 s") as exc:
        env.step(u)
    assert exc.value.robot == "R3"
    u[2, 1] = -np.inf
    with pytest.raises(qf.errors.NonFiniteError, match="'R3'"):
        env.step(u)
    assert env.stepper.k == 0                     # a refused step does not advance
    assert env.step(np.zeros((3, 2), dtype=np.float32))[4]["t"] == pytest.approx(sc.dt)
    assert env.step(np.zeros((3, 2), dtype=int))[4]["t"] == pytest.approx(2 * sc.dt)
    bad = FormationGymEnv(sc, None, reward=lambda s, b, a: "x")
    bad.reset()
    with pytest.raises(qf.InvalidInputError, match="one number"):
        bad.step(np.zeros((3, 2)))
    bad = FormationGymEnv(sc, None, reward=lambda s, b, a: np.nan)
    bad.reset()
    with pytest.raises(qf.InvalidInputError, match="not finite"):
        bad.step(np.zeros((3, 2)))


def test_a_mixed_team_has_each_robots_own_speed_limit_as_its_action_bound():
    sc = qf.scenarios.paper_line(duration=1.0)
    mixed = sc.replace(robot={"R1": qf.SingleIntegrator(max_speed=0.5),
                              "R2": qf.Unicycle(max_speed=0.3),
                              "R3": qf.SingleIntegrator(max_speed=0.7)})
    env = FormationGymEnv(mixed, "sampled")
    np.testing.assert_array_equal(env.action_space.high,
                                  [[0.5, 0.5], [0.3, 0.3], [0.7, 0.7]])
    np.testing.assert_array_equal(env.action_space.low, -env.action_space.high)
    vec = qf.envs.FormationVectorEnv(2, mixed, "sampled")
    np.testing.assert_array_equal(vec.single_action_space.high, env.action_space.high)


def test_robots_that_turn_are_rendered_with_their_headings():
    import qpformation as qf
    from qpformation.envs import FormationGymEnv, parallel_env

    scenario = qf.scenarios.paper_line(robot=qf.Unicycle(), duration=1.0)
    gym_env = FormationGymEnv(scenario, shield=None, render_mode="rgb_array")
    gym_env.reset(seed=0)
    assert gym_env.render().shape == (480, 480, 3)
    pz_env = parallel_env(scenario, shield=None, render_mode="rgb_array")
    pz_env.reset(seed=0)
    assert pz_env.render().shape == (480, 480, 3)
