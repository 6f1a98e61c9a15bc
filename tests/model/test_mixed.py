"""Mixed teams: one robot model per robot, stepped group by group."""

from __future__ import annotations

import numpy as np
import pytest

import qpformation as qf

MODELS = {"R1": qf.CarLike(), "R2": qf.Unicycle(max_speed=0.3), "R3": qf.SingleIntegrator(0.4)}


def test_a_mapping_becomes_a_mixed_team_in_row_order():
    sc = qf.scenarios.paper_line().replace(robot=dict(reversed(list(MODELS.items()))))
    team = sc.robot
    assert isinstance(team, qf.MixedTeam)
    assert team.robots == sc.robots
    assert team.models == tuple(MODELS[r] for r in sc.robots)
    net = sc.network
    assert net.models == ("CarLike", "Unicycle", "SingleIntegrator")
    assert net.model == "MixedTeam"
    np.testing.assert_array_equal(net.max_speeds, [0.2, 0.3, 0.4])
    assert net.max_speed == 0.4
    assert team.state_names == ("x", "y", "theta")
    assert team.input_names == ("v", "steering", "omega", "vx", "vy")
    assert sc.to_dict()["robot"] == {"type": "MixedTeam",
                                     "robots": {r: m.to_dict() for r, m in MODELS.items()}}


def test_each_robot_moves_as_its_own_model():
    team = qf.MixedTeam(("R1", "R2", "R3"), tuple(MODELS.values()))
    rng = np.random.default_rng(1)
    q = rng.normal(size=(3, 2))
    heads = rng.uniform(-np.pi, np.pi, 3)
    state = team.initial_state(q, heads)
    np.testing.assert_array_equal(state[:, :2], q)
    np.testing.assert_array_equal(state[:, 2], heads)        # the point robot keeps one too
    u = rng.normal(size=(3, 2))
    f = np.array([1.0, 0.5, 0.0])
    step = team.step(state, u, 0.1, f)
    for i, (_r, m) in enumerate(MODELS.items()):
        own = m.initial_state(q[i:i + 1], heads[i:i + 1])
        alone = m.step(own, u[i:i + 1], 0.1, f[i:i + 1])
        cols = [team.state_names.index(c) for c in m.state_names]
        np.testing.assert_array_equal(step.state[i, cols], alone.state[0])
        np.testing.assert_array_equal(step.velocity[i], alone.velocity[0])
        icols = [team.input_names.index(c) for c in m.input_names]
        np.testing.assert_array_equal(step.inputs[i, icols], alone.inputs[0])
        others = [j for j in range(len(team.input_names)) if j not in icols]
        assert np.isnan(step.inputs[i, others]).all()
    assert step.state[2, 2] == heads[2]                      # no turn for a point robot


def test_bad_mixed_teams_are_named():
    with pytest.raises(qf.InvalidInputError, match="2 robots but 1 models"):
        qf.MixedTeam(("R1", "R2"), (qf.CarLike(),))
    with pytest.raises(qf.errors.InvalidTypeError, match="robot 'R2''s model is a MixedTeam|"
                                                         "robot 'R2'"):
        qf.MixedTeam(("R1", "R2"), (qf.CarLike(), qf.MixedTeam(("a",), (qf.CarLike(),))))
    with pytest.raises(qf.errors.InvalidTypeError, match="robot 'R1'"):
        qf.MixedTeam(("R1",), ("car",))


@pytest.mark.parametrize("controller", ["closed-form", "qp-exact", "qp-osqp"])
def test_every_controller_runs_a_mixed_team(controller):
    sc = qf.scenarios.paper_line().replace(robot=MODELS)
    ctrl = qf.controllers.make_controller(controller)
    r = qf.simulate(sc, ctrl)
    assert r.models == ("CarLike", "Unicycle", "SingleIntegrator")
    final = np.linalg.norm(r.positions[-1] - r.setpoints()[-1], axis=1)
    assert (final < 0.05).all()
    speeds = np.linalg.norm(r.velocities, axis=2).max(axis=0)
    assert (speeds <= np.array([0.2, 0.3, 0.4]) * (1 + 1e-9)).all()
    loaded = qf.SimResult.from_dict(r.to_dict()) if hasattr(qf.SimResult, "from_dict") else r
    assert qf.metrics.summary(loaded)["price_of_safety"] >= 0


def test_the_centralised_qp_keeps_each_robots_speed():
    sc = qf.scenarios.paper_line().replace(robot={"R1": qf.SingleIntegrator(0.2),
                                                  "R2": qf.SingleIntegrator(0.35),
                                                  "R3": qf.SingleIntegrator(0.5)})
    for safety in ("paper", "sampled"):
        r = qf.simulate(sc, qf.CentralisedQP(safety=safety,
                                             fault_tolerant=safety == "sampled"))
        speeds = np.linalg.norm(r.velocities, axis=2).max(axis=0)
        assert (speeds <= np.array([0.2, 0.35, 0.5]) * (1 + 1e-9)).all()
        assert speeds[2] > 0.2                 # the fast robot used its own limit
        if safety == "sampled":                # the stop of R3 included
            assert r.constraint_values.max() <= 0
