"""The sampled guarantee on robots that turn: unicycles, cars and mixed teams.

A unicycle's or a car's reference point moves along arcs within a step (its own loop
holds ``(v, ω)`` between sub-steps), not along ``dt·u``; the rows bound that arc
(``docs/design.md``, *Robots that turn*), and a car is commanded only inside the cone
of velocities it realises through the whole step. The theorem is the point robots':
every ``g ≤ 0`` at step ``k`` ⇒ every ``g ≤ 0`` at step ``k + 1`` on the model's own
exact integration, whatever subset of robots is stopped, slowed or failed.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from support.teams import KINDS, random_model, random_team

import qpformation as qf
from qpformation.controllers import control_step
from qpformation.qp.sampled import motion_bounds

pytestmark = pytest.mark.filterwarnings("ignore::qpformation.errors.SampledFixedPointWarning")


@st.composite
def _turning_case(draw, kinds=KINDS, mixed=False):
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 12))
    names, q, cons, offsets, goal, r = random_team(rng, n, ellipses=draw(st.booleans()))
    assume(cons)
    dt = float(rng.choice([0.01, 0.05, 0.2, 0.5]))
    if mixed:
        robot = {nm: random_model(rng, str(rng.choice(kinds)), float(rng.uniform(0.05, 2.0)),
                                  dt) for nm in names}
    else:
        robot = random_model(rng, str(rng.choice(kinds)), float(rng.uniform(0.05, 2.0)), dt)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", qf.QPFormationWarning)
            sc = qf.Scenario(formation=qf.FormationGraph(lead="R0", goal=goal, edges=offsets),
                             constraints=qf.ConstraintGraph(cons),
                             initial={nm: tuple(p) for nm, p in zip(names, q)},
                             robot=robot, duration=10.0, dt=dt,
                             headings={nm: float(h) for nm, h in
                                       zip(names, rng.uniform(-np.pi, np.pi, n))})
    except qf.errors.ConditionOneError:
        assume(False)
    factor = rng.choice([0.0, 1.0, -1.0], size=n)
    factor = np.where(factor < 0, rng.uniform(0, 1, size=n), factor)
    gain = float(rng.uniform(0.2, 5.0))
    gamma = float(rng.choice([1.0, 0.5, 0.1, rng.uniform(0.01, 1.0)]))
    return sc, factor, gain, gamma


def _check_one_step(sc, factor, gain, gamma, **options):
    q = sc.initial_positions()
    g0 = sc.network.constraint_values(q)
    assume((g0 <= 0).all())
    state = sc.robot.initial_state(q, sc.initial_headings())
    out = control_step(sc, qf.QPSafetyFilter(gain=gain, safety="sampled", gamma=gamma,
                                             **options), q)
    step = sc.robot.step(state, out.u, sc.dt, factor)
    g1 = sc.network.constraint_values(step.state[:, :2])
    assert (g1 <= 0).all(), f"g(k+1) = {g1.max()} from g(k) = {g0[np.argmax(g1)]}"
    return out, step


@settings(max_examples=300)
@given(_turning_case(kinds=("unicycle",)))
def test_one_step_keeps_every_constraint_for_unicycles(case):
    _check_one_step(*case)


@settings(max_examples=300)
@given(_turning_case(kinds=("car",)))
def test_one_step_keeps_every_constraint_for_cars(case):
    sc, factor, gain, gamma = case
    out, _ = _check_one_step(sc, factor, gain, gamma)
    # the car realises its command: it lies in the cone of its heading
    heading = sc.initial_headings()
    a = out.u[:, 0] * np.cos(heading) + out.u[:, 1] * np.sin(heading)
    b = out.u[:, 1] * np.cos(heading) - out.u[:, 0] * np.sin(heading)
    assert (np.abs(b) <= sc.robot.cone * np.abs(a) * (1 + 1e-9) + 1e-15).all()


@settings(max_examples=300)
@given(_turning_case(mixed=True))
def test_one_step_keeps_every_constraint_for_mixed_teams(case):
    _check_one_step(*case)


@settings(max_examples=100)
@given(_turning_case(mixed=True), st.floats(0.0, 1.0))
def test_give_keeps_the_one_step_guarantee_on_turning_robots(case, share):
    sc, factor, gain, gamma = case
    net = sc.network
    room = [c.radius - np.sqrt(c.critical_radius ** 2) for c in net.constraints
            if isinstance(c, qf.RangeConstraint)]
    sp = sc.formation.setpoints()
    room += [c.radius - float(np.linalg.norm(np.subtract(sp[c.target], sp[c.source])))
             for c in net.constraints if isinstance(c, qf.RangeConstraint)]
    assume(room and min(room) > 0)
    give = 0.99 * share * min(room)
    assume(give > 0)
    _check_one_step(sc, factor, gain, gamma, give=give)


def test_without_the_arc_bound_a_unicycle_breaks_a_constraint(monkeypatch):
    """The arc terms are needed: with ρ = 0 a unicycle pressed at its range breaks it."""
    import qpformation.qp.rows as rows
    real = rows.motion_bounds

    def straight(network, dt):
        mb = real(network, dt)
        return type(mb)(mb.speed, np.zeros_like(mb.arc), mb.forward, mb.reverse, mb.steers)

    broken = 0
    rng = np.random.default_rng(3)
    for _k in range(200):
        uni = qf.Unicycle(reference_distance=0.05, max_speed=1.0, max_turn_rate=np.inf,
                          substep=0.5)
        sc = qf.scenarios.paper_line(n=2, stop_robot=None, robot=uni).replace(dt=0.5)
        d = 1.6 * (1 - 1e-4 * rng.uniform())
        ang = rng.uniform(-np.pi, np.pi)
        q = np.array([[0.0, 0.0], [d * np.cos(ang), d * np.sin(ang)]])
        heads = rng.uniform(-np.pi, np.pi, 2)
        with monkeypatch.context() as mp:
            mp.setattr(rows, "motion_bounds", straight)
            out = control_step(sc, qf.QPSafetyFilter(safety="sampled", gain=5.0), q,
                               headings=heads)
        st_ = sc.robot.step(sc.robot.initial_state(q, heads), out.u, sc.dt,
                            np.array([0.0, 1.0]))
        broken += int((sc.network.constraint_values(st_.state[:, :2]) > 0).any())
    assert broken > 0


def test_motion_bounds_of_each_model():
    dt = 0.1
    uni = qf.Unicycle(reference_distance=0.2, max_speed=0.4, max_turn_rate=1.0, substep=0.01)
    car = qf.CarLike(wheelbase=0.3, reference_distance=0.15, max_speed=0.2,
                     max_steering_angle=0.6, substep=0.01)
    sc = qf.scenarios.paper_line().replace(robot={"R1": qf.SingleIntegrator(0.3), "R2": uni,
                                                  "R3": car}, dt=dt)
    mb = motion_bounds(sc.network, dt)
    assert mb.arc[0] == 0.0 and not mb.steers[0] and np.isinf(mb.forward[0])
    assert mb.arc[1] == pytest.approx(0.5 * min(0.4 / 0.2, 1.0) * 0.01)
    c = car.cone
    sin_beta = c / np.hypot(1, c)
    assert mb.arc[2] == pytest.approx(0.5 * 0.2 * sin_beta / 0.15 * 0.01)
    assert mb.forward[2] == pytest.approx(c)
    assert mb.reverse[2] == pytest.approx(np.tan(np.arctan(c) - 0.2 * dt * sin_beta / 0.15))
    assert mb.steers[2]
    np.testing.assert_array_equal(mb.speed, [0.3, 0.4, 0.2])


class _Walker:
    """A user's robot model that does not say how it moves within a step."""

    max_speed = 0.2
    state_names = ("x", "y")
    input_names = ("vx", "vy")

    def initial_state(self, positions, headings=None):
        return np.array(positions, dtype=float)

    def step(self, state, u, dt, speed_factor):
        return qf.SingleIntegrator(0.2).step(state, u, dt, speed_factor)

    def to_dict(self):
        return {"type": "Walker"}


def test_what_the_turning_guarantee_does_not_cover_is_refused():
    line = qf.scenarios.paper_line()
    walker = line.replace(robot={"R1": qf.SingleIntegrator(), "R2": _Walker(),
                                 "R3": qf.CarLike()})
    with pytest.raises(qf.InvalidInputError, match=r"the model of robot 'R2' \(_Walker\) "
                                                   "does not say how its reference point"):
        qf.simulate(walker, qf.QPSafetyFilter(safety="sampled"))
    # a car whose own loop lets its heading overshoot keeps no forward cone
    slow_loop = line.replace(robot=qf.CarLike(reference_distance=0.05, max_speed=1.0,
                                              substep=0.2), dt=0.2)
    with pytest.raises(qf.InvalidInputError, match="robot 'R1' \\(CarLike\\) moves max_speed "
                                                   "× sub-step = 1 m/s × 0.2 s"):
        qf.simulate(slow_loop, qf.QPSafetyFilter(safety="sampled"))
    with pytest.raises(qf.InvalidInputError,
                       match=r"point robots only, not robot 'R2' \(Unicycle\)"):
        qf.simulate(walker.replace(robot={"R1": qf.SingleIntegrator(), "R2": qf.Unicycle(),
                                          "R3": qf.CarLike()}),
                    qf.CentralisedQP(safety="sampled"))
    for bad, match in ((lambda: qf.Unicycle(reference_distance=0.0), "reference_distance"),
                       (lambda: qf.CarLike(reference_distance=0.0), "reference_distance"),
                       (lambda: qf.CarLike(max_steering_angle=0.0), "max_steering_angle"),
                       (lambda: qf.CarLike(max_steering_angle=1.6), "max_steering_angle")):
        with pytest.raises(qf.InvalidInputError, match=match):
            bad()


def test_a_mapping_must_name_every_robot_and_no_other():
    line = qf.scenarios.paper_line()
    with pytest.raises(qf.InvalidInputError, match="no model for robot 'R3'"):
        line.replace(robot={"R1": qf.CarLike(), "R2": qf.CarLike()})
    with pytest.raises(qf.InvalidInputError, match="unknown robot 'R9'"):
        line.replace(robot={"R1": qf.CarLike(), "R2": qf.CarLike(), "R3": qf.CarLike(),
                            "R9": qf.CarLike()})
    with pytest.raises(qf.errors.InvalidTypeError, match=r"Scenario.robot\['R2'\] must be a robot "
                                                  "model, got 'car'"):
        line.replace(robot={"R1": qf.CarLike(), "R2": "car", "R3": qf.CarLike()})


def test_a_blocked_car_turns_in_its_other_cone():
    """A car whose nominal's cone only stretches its edge reverses, turning, instead."""
    sc = qf.Scenario(
        formation=qf.FormationGraph(lead="R1", goal=(0.0, 5.0),
                                    edges=[("R1", "R2", (1.0, -1.0))]),
        constraints=qf.ConstraintGraph([qf.RangeConstraint("R2", "R1", 1.6, 1.3)]),
        initial={"R1": (0.0, 0.0), "R2": (0.0, -1.5999)}, robot=qf.CarLike(), dt=0.05)
    # R2 at the range limit below R1, heading down-right: its set-point (1, −1) is ahead
    # of it (a forward nominal), but every command of its forward cone moves it away
    heads = np.array([np.pi / 2, -0.4])
    out = control_step(sc, qf.QPSafetyFilter(safety="sampled"), sc.initial_positions(),
                       headings=heads)
    u = out.u[1]
    e1 = np.array([np.cos(heads[1]), np.sin(heads[1])])
    assert np.linalg.norm(u) > 0.01 and u @ e1 < 0     # it moves, in reverse
    assert u[1] > 0                                    # towards its leader
