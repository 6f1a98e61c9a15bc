"""The paper's §VI experiment with car-like (and unicycle) robots.

Run with ``-s`` to see the measured numbers.
"""

from __future__ import annotations

import numpy as np
import pytest

import qpformation as qf
from qpformation.controllers import controller_names, make_controller
from qpformation.experiment import load_experiment

CONTROLLERS = ["closed-form", "qp-exact"]
SENSING = qf.Sensing(noise_std=0.02, latency=0.1, loss_probability=0.1)
SEEDS = range(20)
BLIND = 2.0          # [m] the robots are blind beyond 2 m (§VI)


def _controller(name):
    assert name.partition(":")[0] in controller_names(), f"{name!r} is not registered"
    return make_controller(name, gain=1.0)


def _wait_motion(res, robot, start, end):
    """Largest displacement [m] of ``robot`` from where it was at ``start``, over [start, end]."""
    i = res.robots.index(robot)
    sel = (res.t >= start - 1e-9) & (res.t <= end + 1e-9)
    p = res.positions[sel, i]
    return float(np.linalg.norm(p - p[0], axis=1).max())


@pytest.mark.parametrize("robot", ["car", "unicycle"])
@pytest.mark.parametrize("name", CONTROLLERS)
def test_paper_experiment_with_nonholonomic_robots(name, robot):
    controller = _controller(name)
    sc = qf.scenarios.paper_line(robot=robot)
    res = qf.simulate(sc, controller)
    stop = sc.faults[0]
    worst = float(res.edge_distances().max())
    moved = {r: _wait_motion(res, r, stop.end - 1.0, stop.end) for r in ("R1", "R2")}
    final = np.linalg.norm(res.positions[-1] - res.setpoints()[-1], axis=1)
    print(f"\n{name} / {robot}: worst edge {worst:.4f} m; moved in the last second of the "
          f"stop R1 {moved['R1'] * 100:.2f} cm, R2 {moved['R2'] * 100:.2f} cm; final errors "
          + ", ".join(f"{r} {e * 100:.3f} cm" for r, e in zip(res.robots, final)))
    assert worst <= BLIND
    assert moved["R1"] < 0.05 and moved["R2"] < 0.05
    assert (final < 0.05).all()
    # the robots drove as their model allows: headings recorded, steering within its limit
    assert res.headings is not None
    if robot == "car":
        assert (np.abs(res.inputs[..., 1]) <= sc.robot.max_steering_angle + 1e-12).all()


@pytest.mark.parametrize("name", CONTROLLERS)
def test_paper_car_with_sensing_effects_20_seeds(name):
    controller = _controller(name)
    sc = qf.scenarios.paper_line(robot="car", sensing=SENSING)
    worst, unsafe, steps = [], 0, 0
    # the 20 seeds as one batch: each run equals its lone run bit for bit (tests/sim)
    for _, res in qf.simulate_batch_iter([sc] * len(SEEDS), controller, seeds=list(SEEDS)):
        worst.append(float(res.edge_distances().max()))
        unsafe += int((res.constraint_values >= 0).any(axis=1).sum())
        steps += len(res.t)
    print(f"\n{name} / car, σ=2 cm, 100 ms, 10 % loss, {len(worst)} seeds: worst edge "
          f"{max(worst):.4f} m (seed {int(np.argmax(worst))}); unsafe steps (some g >= 0) "
          f"{unsafe} of {steps}")
    assert max(worst) <= BLIND


@pytest.mark.parametrize("name", CONTROLLERS)
def test_car_that_must_steer(name):
    """The goal off the line, (3, 6): the cars turn, within their steering limit.

    The goal is 6.7 m away instead of 6 m, so the run is 60 s long (at 45 s the
    point robots of the same scenario are not within 5 cm of their set-points yet
    either).
    """
    controller = _controller(name)
    sc = qf.scenarios.paper_line(robot="car", goal=(3.0, 6.0), duration=60.0)
    res = qf.simulate(sc, controller)
    steer = res.inputs[..., res.meta["input_names"].index("steering")]
    dmax = sc.robot.max_steering_angle
    final = np.linalg.norm(res.positions[-1] - res.setpoints()[-1], axis=1)
    print(f"\n{name} / car to (3, 6): worst edge {res.edge_distances().max():.4f} m; heading "
          f"swing {np.ptp(res.headings, axis=0).round(2).tolist()} rad; final errors "
          + ", ".join(f"{e * 100:.2f} cm" for e in final))
    assert res.edge_distances().max() <= BLIND
    assert (np.abs(steer) <= dmax + 1e-12).all()
    assert np.isclose(np.abs(steer), dmax).any()          # the steering limit did bind
    assert (np.ptp(res.headings, axis=0) > 0.5).all()
    assert (final < 0.05).all()


def _car_and_point(name, scenario):
    point = scenario.replace(robot=qf.SingleIntegrator(scenario.robot.max_speed), headings=None)
    return qf.simulate(scenario, _controller(name)), qf.simulate(point, _controller(name))


def test_on_the_paper_line_the_car_is_the_point_robot():
    """Goal on the axis, headings along it: the cars never steer (paper_line(robot="car"))."""
    car, point = _car_and_point("closed-form", qf.scenarios.paper_line(robot="car"))
    dev = np.linalg.norm(car.positions - point.positions, axis=-1).max()
    print(f"\nclosed-form, goal (0, 6), headings +y: car - point at most {dev:.2g} m")
    assert dev < 1e-9


@pytest.mark.parametrize("name", CONTROLLERS)
def test_paper_car_toml_steers_and_differs_from_the_point_robot(name):
    """experiments/paper_car.toml: off-axis goal, headings off the path; where cars differ."""
    exp = load_experiment("paper_car")
    sc = exp.scenario(0)
    car, point = _car_and_point(name, sc)
    names = car.meta["input_names"]
    steer = car.inputs[..., names.index("steering")]
    speed = car.inputs[..., names.index("v")]
    dmax = sc.robot.max_steering_angle
    at_limit = np.isclose(np.abs(steer), dmax, rtol=1e-9, atol=0).sum(axis=0)
    reverse = (speed < -1e-12 * sc.robot.max_speed).sum(axis=0)
    dev = np.linalg.norm(car.positions - point.positions, axis=-1).max(axis=0)
    sc_car, sc_pt = qf.metrics.summary(car), qf.metrics.summary(point)
    print(f"\n{name}: car - point up to {dev.round(3).tolist()} m; at the steering limit "
          f"{at_limit.tolist()} samples, reversing {reverse.tolist()}; lead at its goal "
          f"{sc_car['lead_time_to_goal']} s (point {sc_pt['lead_time_to_goal']} s); team path "
          f"{sc_car['path_length']:.2f} m (point {sc_pt['path_length']:.2f} m); g >= 0 on "
          f"{sc_car['unsafe_steps']} edge-samples (point {sc_pt['unsafe_steps']})")
    assert (np.abs(steer) <= dmax + 1e-12).all()
    assert (at_limit > 100).all()                 # every car steers at its limit
    assert (reverse > 0).all()                    # and backs up to turn round
    assert (dev > 1.0).all()                      # the paths are not the point robots'
    assert sc_car["lead_time_to_goal"] > sc_pt["lead_time_to_goal"] + 5.0
    assert sc_car["path_length"] > sc_pt["path_length"]
    # and still the task of §VI: the team waits for R3, nobody goes blind, all arrive
    assert car.edge_distances().max() < BLIND
    final = np.linalg.norm(car.positions[-1] - car.setpoints()[-1], axis=1)
    assert (final < 0.01).all()
