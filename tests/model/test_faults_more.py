"""Faults beyond Stop and Slow: Fail and SensorDropout."""

from __future__ import annotations

import math

import numpy as np
import pytest

import qpformation as qf
from qpformation.sim.sensors import make_sensor

DT = 0.05
VEL = np.array([[0.1, 0.2], [0.05, -0.1], [-0.2, 0.15]])


def _linear(t):
    return np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.0]]) + VEL * t


def _views(sensing, faults, steps, seed=0):
    net = qf.scenarios.paper_line(stop_robot=None, duration=5.0).network
    sensor = make_sensor(sensing, net, DT, seed, tuple(faults))
    t = np.arange(steps) * DT
    vs = [sensor.observe(float(s), _linear(s)) for s in t]
    return net, t, np.array([v.leader for v in vs]), np.array([v.source for v in vs])


# --------------------------------------------------------------------------------------
# Fail


def test_fail_is_for_good():
    f = qf.Fail("R3", 10.0)
    assert f.at == 10.0 and f.start == 10.0 and math.isinf(f.duration)
    assert not f.active(9.99) and f.active(10.0) and f.active(1e9)
    assert f.speed_factor() == 0.0 and f.silent(10.0) and not f.silent(9.99)
    assert not f.blind(11.0)
    assert qf.Fail("R3", at=10.0) == f == qf.Fail(robot="R3", start=10.0)
    assert f.to_dict() == {"type": "Fail", "robot": "R3", "start": 10.0, "duration": None,
                           "at": 10.0}
    assert repr(f) == "Fail(robot='R3', at=10.0)"


@pytest.mark.parametrize("sensing", [qf.PerfectSensing(), qf.Sensing(),
                                     qf.Sensing(noise_std=0.02, loss_probability=0.2)],
                         ids=["perfect", "zero-effects", "noisy-lossy"])
def test_observers_hold_the_last_message_of_a_failed_robot(sensing):
    at = 1.0
    net, t, leader, source = _views(sensing, [qf.Fail("R2", at)], 60, seed=3)
    r2 = net.index("R2")
    of_r2_l = np.flatnonzero(net.leader == r2)            # R3 follows R2
    of_r2_l = of_r2_l[of_r2_l != r2]
    of_r2_s = np.flatnonzero(net.source == r2)            # R1 keeps R2 in range
    assert len(of_r2_l) and len(of_r2_s)
    after = t >= at
    for views, rows in ((leader, of_r2_l), (source, of_r2_s)):
        frozen = views[after][:, rows]
        np.testing.assert_array_equal(frozen, np.broadcast_to(frozen[0], frozen.shape))
        if isinstance(sensing, qf.PerfectSensing) or sensing.exact:
            # the last message is the sample at which it stopped: its final position
            np.testing.assert_allclose(frozen[0], _linear(at)[[r2] * len(rows)],
                                       atol=1e-12)
    # views of the robots that did not fail still change
    r1 = net.index("R1")
    of_r1 = np.flatnonzero(net.leader == r1)
    of_r1 = of_r1[of_r1 != r1]
    assert (np.abs(np.diff(leader[after][:, of_r1], axis=0)) > 0).any()


def test_fail_with_latency_holds_the_last_message_sent_before():
    at, latency = 1.0, 0.1
    net, t, _, source = _views(qf.Sensing(latency=latency), [qf.Fail("R2", at)], 60)
    rows = np.flatnonzero(net.source == net.index("R2"))
    late = t >= at + latency - 1e-9
    # messages sent up to `at` still arrive until at + latency; the last one was sent at
    # `at`, the sample at which R2 stopped, and shows R2 where it stays
    np.testing.assert_allclose(source[late][:, rows],
                               np.broadcast_to(_linear(at)[net.index("R2")],
                                               source[late][:, rows].shape), atol=1e-12)
    between = (t >= at) & (t < at + latency - 1e-9)
    assert between.any()
    np.testing.assert_allclose(source[between][:, rows[0]],
                               [_linear(s - latency)[net.index("R2")] for s in t[between]],
                               atol=1e-12)


def test_failed_robot_stops_and_the_team_waits():
    sc = qf.scenarios.paper_line(faults=[qf.Fail("R3", 10.0)], duration=30.0)
    res = qf.simulate(sc, qf.ClosedFormSwitching(gain=1.0))
    k = int(round(10.0 / DT))
    r3 = res.robots.index("R3")
    np.testing.assert_array_equal(res.positions[k:, r3],
                                  np.broadcast_to(res.positions[k, r3], (len(res.t) - k, 2)))
    assert (res.speed_factor[k:-1, r3] == 0).all() and (res.speed_factor[:k, r3] == 1).all()
    # the sensor held R3's last message, so the recorded g must be the true one
    net = sc.network
    truth = np.array([net.constraint_values(q) for q in res.positions])
    np.testing.assert_allclose(res.constraint_values, truth, rtol=0, atol=1e-12)
    assert res.edge_distances().max() <= 2.0
    # R1 and R2 wait near R3 instead of going on to the goal
    assert res.positions[-1, res.robots.index("R1"), 1] < 3.0


# --------------------------------------------------------------------------------------
# SensorDropout


@pytest.mark.parametrize("sensing", [qf.PerfectSensing(), qf.Sensing(noise_std=0.01)],
                         ids=["perfect", "noisy"])
def test_sensor_dropout_freezes_the_robots_own_views(sensing):
    start, duration = 1.0, 0.5
    net, t, leader, source = _views(sensing, [qf.SensorDropout("R2", start, duration)], 60)
    r2 = net.index("R2")
    own_s = np.flatnonzero(net.target == r2)              # R2 keeps R3 in range
    assert len(own_s)
    during = (t >= start - 1e-9) & (t < start + duration - 1e-9)
    before = np.flatnonzero(t < start - 1e-9)[-1]
    for views, rows in ((leader, [r2]), (source, own_s)):
        np.testing.assert_array_equal(views[during][:, rows],
                                      np.broadcast_to(views[before, rows],
                                                      views[during][:, rows].shape))
        after = t >= start + duration - 1e-9
        assert (np.abs(np.diff(views[after][:, rows], axis=0)) > 0).all()
    # the others' views of R2 are not affected
    seen_by_others = np.flatnonzero(net.source == r2)
    assert (np.abs(np.diff(source[during][:, seen_by_others], axis=0)) > 0).all()


def test_sensor_dropout_does_not_stop_the_robot():
    sc = qf.scenarios.paper_line(faults=[qf.SensorDropout("R2", 5.0, 3.0)], duration=12.0)
    res = qf.simulate(sc, qf.ClosedFormSwitching(gain=1.0))
    assert (res.speed_factor == 1).all()
    r2 = res.robots.index("R2")
    k0, k1 = int(5.0 / DT), int(8.0 / DT)
    assert np.linalg.norm(res.positions[k1, r2] - res.positions[k0, r2]) > 0.1
    net = sc.network
    truth = np.array([net.constraint_values(q) for q in res.positions])
    np.testing.assert_allclose(res.constraint_values, truth, rtol=0, atol=1e-12)
    assert res.faults[0]["type"] == "SensorDropout"


# --------------------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize("make, field", [
    (lambda: qf.Fail("R3", -1.0), "Fail('R3').at"),
    (lambda: qf.Fail("R3", float("nan")), "Fail('R3').at"),
    (lambda: qf.Fail("R3", math.inf), "Fail('R3').at"),
    (lambda: qf.Fail("", 1.0), "Fail.robot"),
    (lambda: qf.SensorDropout("R2", 1.0, 0.0), "SensorDropout('R2').duration"),
    (lambda: qf.SensorDropout("R2", -1.0, 1.0), "SensorDropout('R2').start"),
])
def test_bad_faults(make, field):
    with pytest.raises(qf.QPFormationError, match=field.replace("(", r"\(").replace(")", r"\)")):
        make()


def test_fault_of_unknown_robot():
    with pytest.raises(qf.QPFormationError, match="R9"):
        qf.scenarios.paper_line(faults=[qf.Fail("R9", 1.0)])
    with pytest.raises(qf.QPFormationError, match="R9"):
        qf.scenarios.paper_line(faults=[qf.SensorDropout("R9", 1.0, 1.0)])


def test_fail_robot_type():
    with pytest.raises(qf.QPFormationError, match="Fail.robot") as exc:
        qf.Fail(3, 1.0)  # type: ignore[arg-type]
    assert isinstance(exc.value, TypeError)
