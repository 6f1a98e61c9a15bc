"""Noisy, late and lossy sensing of neighbours."""

from __future__ import annotations

import numpy as np
import pytest

import qpformation as qf
import qpformation.model.modes
from qpformation.sim.sensors import make_sensor

DT = 0.05


def _net():
    return qf.scenarios.paper_line(stop_robot=None, duration=5.0).network


def _run_sensor(sensing, positions_at, steps, seed=0, faults=()):
    """Feed a sensor scripted true positions; stack its views."""
    net = _net()
    sensor = make_sensor(sensing, net, DT, seed, tuple(faults))
    out = {"t": [], "q": [], "leader": [], "source": [], "lv": [], "sv": []}
    for k in range(steps):
        t = k * DT
        q = positions_at(t)
        vw = sensor.observe(t, q)
        np.testing.assert_array_equal(vw.own, q)        # a robot knows itself exactly
        out["t"].append(t)
        out["q"].append(q)
        out["leader"].append(vw.leader)
        out["source"].append(vw.source)
        out["lv"].append(vw.leader_velocity)
        out["sv"].append(vw.source_velocity)
    return net, {k: np.array(v) for k, v in out.items()}


VEL = np.array([[0.1, 0.2], [0.05, -0.1], [-0.2, 0.15]])


def _linear(t):
    return np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.0]]) + VEL * t


# --------------------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize("kwargs, field", [
    ({"noise_std": -0.01}, "Sensing.noise_std"),
    ({"noise_std": float("nan")}, "Sensing.noise_std"),
    ({"latency": -0.1}, "Sensing.latency"),
    ({"latency": float("inf")}, "Sensing.latency"),
    ({"loss_probability": 1.0}, "Sensing.loss_probability"),
    ({"loss_probability": -0.1}, "Sensing.loss_probability"),
    ({"loss_probability": 1.5}, "Sensing.loss_probability"),
    ({"velocity_smoothing": -1.0}, "Sensing.velocity_smoothing"),
])
def test_bad_sensing(kwargs, field):
    with pytest.raises(qf.QPFormationError, match=field) as exc:
        qf.Sensing(**kwargs)
    assert isinstance(exc.value, ValueError)


def test_bad_sensing_type():
    with pytest.raises(qf.QPFormationError, match="Sensing.latency") as exc:
        qf.Sensing(latency="100ms")  # type: ignore[arg-type]
    assert isinstance(exc.value, TypeError)


def test_bad_seed():
    sc = qf.scenarios.paper_line(sensing=qf.Sensing(noise_std=0.01), duration=1.0)
    with pytest.raises(qf.QPFormationError, match="seed"):
        qf.simulate(sc, qf.ClosedFormSwitching(), seed="one")  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------
# off by default: Sensing() is perfect sensing


def test_zero_effects_equal_perfect_sensing():
    _, a = _run_sensor(qf.Sensing(), _linear, 40)
    _, b = _run_sensor(qf.PerfectSensing(), _linear, 40)
    for key in ("leader", "source", "lv", "sv"):
        np.testing.assert_array_equal(a[key], b[key])
    sc = qf.scenarios.paper_line(duration=20.0)
    r1 = qf.simulate(sc, qf.ClosedFormSwitching())
    r2 = qf.simulate(sc.replace(sensing=qf.Sensing()), qf.ClosedFormSwitching(), seed=3)
    np.testing.assert_array_equal(r1.positions, r2.positions)
    np.testing.assert_array_equal(r1.constraint_values, r2.constraint_values)


# --------------------------------------------------------------------------------------
# noise


def test_noise_has_the_given_std_on_what_others_see():
    sigma = 0.02
    net, out = _run_sensor(qf.Sensing(noise_std=sigma), _linear, 2000, seed=11)
    q = out["q"]
    follower = ~net.is_lead
    res_l = (out["leader"] - q[:, net.leader])[:, follower]
    res_s = out["source"] - q[:, net.source]
    res = np.concatenate([res_l.reshape(-1, 2), res_s.reshape(-1, 2)])
    # 16000 draws: the sample std is within 3 % of σ (≈5 standard errors)
    assert abs(res.std() / sigma - 1) < 0.03
    assert np.abs(res.mean(axis=0)).max() < 5 * sigma / np.sqrt(len(res))
    # the lead's own row is its own position, not a message
    np.testing.assert_array_equal(out["leader"][:, net.lead], q[:, net.lead])


def test_same_seed_same_run_other_seed_other_run():
    sens = qf.Sensing(noise_std=0.02, latency=0.1, loss_probability=0.1)
    sc = qf.scenarios.paper_line(duration=10.0, sensing=sens)
    a = qf.simulate(sc, qf.ClosedFormSwitching(), seed=4)
    b = qf.simulate(sc, qf.ClosedFormSwitching(), seed=4)
    c = qf.simulate(sc, qf.ClosedFormSwitching(), seed=5)
    np.testing.assert_array_equal(a.positions, b.positions)
    assert np.abs(a.positions - c.positions).max() > 1e-4
    assert a.meta["scenario"]["sensing"] == sens.to_dict()


# --------------------------------------------------------------------------------------
# latency


@pytest.mark.parametrize("latency", [0.1, 0.07, 0.26])
def test_latency_shows_neighbours_as_they_were(latency):
    net, out = _run_sensor(qf.Sensing(latency=latency), _linear, 60)
    t = out["t"]
    seen_at = np.maximum(t - latency, 0.0)            # before t = 0: the start
    true_then = np.array([_linear(s) for s in seen_at])
    follower = ~net.is_lead
    np.testing.assert_allclose(out["leader"][:, follower],
                               true_then[:, net.leader][:, follower], atol=1e-12)
    np.testing.assert_allclose(out["source"], true_then[:, net.source], atol=1e-12)
    # the velocity estimate of a linear motion, once the latency has passed, is exact
    late = t > latency + 2 * DT
    np.testing.assert_allclose(out["sv"][late], np.broadcast_to(
        VEL[net.source], out["sv"][late].shape), atol=1e-9)


# --------------------------------------------------------------------------------------
# packet loss


def test_lost_messages_hold_the_last_one():
    p = 0.3
    net, out = _run_sensor(qf.Sensing(loss_probability=p), _linear, 1000, seed=2)
    q = out["q"]
    views = np.concatenate([out["leader"][:, ~net.is_lead], out["source"]], axis=1)
    truth = np.concatenate([q[:, net.leader][:, ~net.is_lead], q[:, net.source]], axis=1)
    fresh = np.all(views == truth, axis=2)[1:]
    held = np.all(views[1:] == views[:-1], axis=2)
    assert (fresh | held).all()                 # every view is either new or the last one
    assert not (fresh & held).any()             # (the robots move: the two are distinct)
    rate = 1 - fresh.mean()
    # 3996 messages: the lost fraction is within 5 standard errors of p
    assert abs(rate - p) < 5 * np.sqrt(p * (1 - p) / fresh.size)
    np.testing.assert_array_equal(views[0], truth[0])     # the robots start knowing each other
    # the finite-difference velocity of the held view sums to the views' displacement
    np.testing.assert_allclose(out["sv"][1:].sum(axis=0) * DT,
                               out["source"][-1] - out["source"][0], atol=1e-9)


def test_velocity_smoothing_reduces_estimate_noise():
    raw = _run_sensor(qf.Sensing(noise_std=0.02), _linear, 400, seed=1)[1]
    smooth = _run_sensor(qf.Sensing(noise_std=0.02, velocity_smoothing=0.5), _linear, 400,
                         seed=1)[1]
    net = _net()
    e_raw = (raw["sv"] - VEL[net.source])[50:]
    e_smooth = (smooth["sv"] - VEL[net.source])[50:]
    assert e_smooth.std() < e_raw.std() / 3


# --------------------------------------------------------------------------------------
# the simulator records the true constraint values


@pytest.mark.parametrize("sensing", [
    qf.Sensing(noise_std=0.05), qf.Sensing(latency=0.2), qf.Sensing(loss_probability=0.5)])
def test_recorded_constraint_values_are_true(sensing):
    sc = qf.scenarios.paper_line(duration=25.0, sensing=sensing)
    res = qf.simulate(sc, qf.ClosedFormSwitching(), seed=1)
    net = sc.network
    truth = np.array([net.constraint_values(q) for q in res.positions])
    np.testing.assert_allclose(res.constraint_values, truth, rtol=0, atol=1e-12)
    # and what the robots saw was not the truth: their modes differ from the true ones
    # at some step (the true modes are recomputed here from the true g)
    true_modes = np.array([qpformation.model.modes.classify(g, net.delta, net.target, net.n)[0]
                           for g in truth])
    assert (true_modes != res.modes).any()
