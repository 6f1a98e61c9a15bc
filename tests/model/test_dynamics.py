"""Unicycle and car-like robots driven through their reference point (design.md: cars)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import qpformation as qf
from qpformation.model.cars import integrate_arc, reference_velocity

N = 1000


def _forward_unicycle(theta, v, omega, ell):
    """ṗ = v e1 + ell ω e2, written out independently of the library."""
    return np.column_stack([v * np.cos(theta) - ell * omega * np.sin(theta),
                            v * np.sin(theta) + ell * omega * np.cos(theta)])


def _forward_car(theta, v, steer, L, ell):
    omega = v * np.tan(steer) / L                      # kinematic bicycle
    return _forward_unicycle(theta, v, omega, ell)


def _state(theta):
    return np.column_stack([np.zeros((len(theta), 2)), theta])


# --------------------------------------------------------------------------------------
# feedback linearisation, no limit binding: the reference point moves at the command


def test_unicycle_linearisation_exact_when_no_limit_binds():
    rng = np.random.default_rng(1)
    model = qf.Unicycle(reference_distance=0.15, max_speed=0.2, max_turn_rate=1.0)
    theta = rng.uniform(-math.pi, math.pi, 4 * N)
    u = rng.uniform(-0.2, 0.2, (4 * N, 2))
    lateral = np.abs(-u[:, 0] * np.sin(theta) + u[:, 1] * np.cos(theta)) / 0.15
    keep = (np.linalg.norm(u, axis=1) < 0.2) & (lateral < 1.0)
    theta, u = theta[keep][:N], u[keep][:N]
    assert len(theta) == N
    inputs, vel, limited = model.command(_state(theta), u)
    assert not limited.any()
    assert model.input_names == ("v", "omega")
    np.testing.assert_allclose(_forward_unicycle(theta, inputs[:, 0], inputs[:, 1], 0.15), u,
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(vel, u, rtol=0, atol=1e-9)


def test_car_linearisation_exact_when_no_limit_binds():
    rng = np.random.default_rng(2)
    model = qf.CarLike(wheelbase=0.3, reference_distance=0.15, max_speed=0.2,
                       max_steering_angle=0.6)
    c = 0.15 * math.tan(0.6) / 0.3
    theta = rng.uniform(-math.pi, math.pi, 8 * N)
    u = rng.uniform(-0.2, 0.2, (8 * N, 2))
    a = u[:, 0] * np.cos(theta) + u[:, 1] * np.sin(theta)
    b = -u[:, 0] * np.sin(theta) + u[:, 1] * np.cos(theta)
    keep = (np.linalg.norm(u, axis=1) < 0.2) & (np.abs(b) < c * np.abs(a))
    theta, u = theta[keep][:N], u[keep][:N]
    assert len(theta) == N
    inputs, vel, limited = model.command(_state(theta), u)
    assert not limited.any()
    assert model.input_names == ("v", "steering")
    assert (np.abs(inputs[:, 1]) <= 0.6).all()
    np.testing.assert_allclose(_forward_car(theta, inputs[:, 0], inputs[:, 1], 0.3, 0.15), u,
                               rtol=0, atol=1e-9)
    np.testing.assert_allclose(vel, u, rtol=0, atol=1e-9)


def test_reference_velocity_matches_forward_kinematics():
    rng = np.random.default_rng(3)
    theta, v, om = rng.normal(size=(3, 50))
    np.testing.assert_allclose(reference_velocity(theta, v, om, 0.2),
                               _forward_unicycle(theta, v, om, 0.2), atol=1e-15)


# --------------------------------------------------------------------------------------
# limits binding: flagged, and the direction kept as well as the limit allows


def test_unicycle_turn_rate_limit_keeps_direction():
    rng = np.random.default_rng(4)
    model = qf.Unicycle(reference_distance=0.15, max_speed=0.2, max_turn_rate=0.5)
    theta = rng.uniform(-math.pi, math.pi, 4 * N)
    u = rng.uniform(-0.2, 0.2, (4 * N, 2))
    lateral = np.abs(-u[:, 0] * np.sin(theta) + u[:, 1] * np.cos(theta)) / 0.15
    keep = (np.linalg.norm(u, axis=1) < 0.2) & (lateral > 0.5 * 1.01)
    theta, u = theta[keep][:N], u[keep][:N]
    inputs, vel, limited = model.command(_state(theta), u)
    assert limited.all()
    np.testing.assert_allclose(np.abs(inputs[:, 1]), 0.5, rtol=1e-12)
    w = _forward_unicycle(theta, inputs[:, 0], inputs[:, 1], 0.15)
    cross = w[:, 0] * u[:, 1] - w[:, 1] * u[:, 0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-12)             # same direction ...
    assert (np.einsum("ij,ij->i", w, u) > 0).all()                  # ... same sense
    assert (np.linalg.norm(w, axis=1) < np.linalg.norm(u, axis=1)).all()


@pytest.mark.parametrize("model", [qf.Unicycle(max_turn_rate=math.inf), qf.CarLike()],
                         ids=["unicycle", "car"])
def test_speed_limit_scales_the_command(model):
    theta = np.full(4, math.pi / 2)
    u = np.array([[0.0, 0.5], [0.0, -0.3], [0.01, 0.4], [0.0, 0.1]])
    _, vel, limited = model.command(_state(theta), u)
    assert limited.tolist() == [True, True, True, False]
    np.testing.assert_allclose(np.linalg.norm(vel[:3], axis=1), 0.2, rtol=1e-12)
    np.testing.assert_allclose(vel[:3] / 0.2, u[:3] / np.linalg.norm(u[:3], axis=1)[:, None],
                               atol=1e-12)


@pytest.mark.parametrize("size", [1e-19, 1e-14])
def test_a_standing_car_records_no_steering(size):
    """A command of rounding size, projected onto the steering cone, is no steering angle."""
    model = qf.CarLike()
    theta = np.zeros(3)
    # lateral commands of norm ``size`` (outside the cone: projected onto its edge), and a
    # small command that does move the car (1e-9 m/s, well above 1e-12 × max_speed)
    u = np.array([[size * 0.1, size], [-size * 0.1, -size], [1e-9, 1e-9]])
    inputs, _, _ = model.command(_state(theta), u)
    np.testing.assert_array_equal(inputs[:2, 1], 0.0)
    assert abs(inputs[2, 1]) == pytest.approx(0.6, rel=1e-12)   # a real, tiny motion steers
    out = model.step(_state(theta), u, 0.05, np.ones(3))
    np.testing.assert_array_equal(out.inputs[:2, 1], 0.0)


def test_the_qp_filter_on_cars_records_no_steering_while_standing():
    sc = qf.scenarios.paper_line(robot="car")
    r = qf.simulate(sc, qf.QPSafetyFilter())
    v, steer = r.inputs[..., 0], r.inputs[..., 1]
    standing = np.abs(v) <= 1e-12 * sc.robot.max_speed
    assert standing.sum() > 100                   # the QP holds cars still (R3's stop, waits)
    assert np.abs(steer[standing]).max() < 1e-9           # was ±0.6 rad (the cone edge)


def test_car_steering_limit_gives_the_nearest_reachable_velocity():
    rng = np.random.default_rng(5)
    L, ell, dmax = 0.3, 0.15, 0.6
    model = qf.CarLike(wheelbase=L, reference_distance=ell, max_speed=0.2, max_steering_angle=dmax)
    c = ell * math.tan(dmax) / L
    theta = rng.uniform(-math.pi, math.pi, 4 * N)
    u = rng.uniform(-0.14, 0.14, (4 * N, 2))
    a = u[:, 0] * np.cos(theta) + u[:, 1] * np.sin(theta)
    b = -u[:, 0] * np.sin(theta) + u[:, 1] * np.cos(theta)
    keep = (np.abs(b) > c * np.abs(a) * 1.01) & (np.linalg.norm(u, axis=1) > 1e-3)
    theta, u = theta[keep][:400], u[keep][:400]
    inputs, vel, limited = model.command(_state(theta), u)
    assert limited.all()
    np.testing.assert_allclose(np.abs(inputs[:, 1]), dmax, rtol=1e-12)
    w = _forward_car(theta, inputs[:, 0], inputs[:, 1], L, ell)
    np.testing.assert_allclose(vel, w, atol=1e-12)
    # brute force: every reachable reference velocity v·(e1 + (ell tanδ/L) e2), δ on a grid
    deltas = np.linspace(-dmax, dmax, 2001)
    e1 = np.column_stack([np.cos(theta), np.sin(theta)])
    e2 = np.column_stack([-np.sin(theta), np.cos(theta)])
    d = e1[:, None, :] + (ell * np.tan(deltas) / L)[None, :, None] * e2[:, None, :]
    vbest = np.einsum("ikj,ij->ik", d, u) / np.einsum("ikj,ikj->ik", d, d)
    best = np.linalg.norm(u[:, None, :] - vbest[..., None] * d, axis=2).min(axis=1)
    err = np.linalg.norm(u - w, axis=1)
    assert (err <= best + 1e-12).all()
    cos_w = np.einsum("ij,ij->i", w, u) / (np.linalg.norm(w, axis=1) * np.linalg.norm(u, axis=1))
    cos_grid = (np.abs(np.einsum("ikj,ij->ik", d, u))
                / (np.linalg.norm(d, axis=2) * np.linalg.norm(u, axis=1)[:, None])).max(axis=1)
    assert (cos_w >= cos_grid - 1e-12).all()          # the nearest reachable direction
    assert (np.linalg.norm(w, axis=1) > 0).all()      # and the car never stalls on it


@pytest.mark.parametrize("model", [qf.Unicycle(max_turn_rate=0.5), qf.CarLike()],
                         ids=["unicycle", "car"])
def test_limited_velocity_keeps_descending(model):
    """u·w >= |w|² for the velocity w the robot makes of any command u: a gradient law
    u = −k∇V (eqs. 3 and 4) still has V̇ = −u·w/k <= −|w|²/k <= 0 under the limits."""
    rng = np.random.default_rng(10)
    theta = rng.uniform(-math.pi, math.pi, N)
    u = rng.normal(scale=0.2, size=(N, 2))
    _, w, limited = model.command(_state(theta), u)
    assert limited.mean() > 0.3                            # the limits do bind here
    uw = np.einsum("ij,ij->i", u, w)
    ww = np.einsum("ij,ij->i", w, w)
    assert (uw >= ww - 1e-15).all()
    assert (ww > 0).all()                                  # and a command is never lost


def test_speed_factor_scales_motion():
    model = qf.CarLike()
    s0 = model.initial_state(np.zeros((3, 2)), np.full(3, 0.3))
    u = np.tile([0.1, 0.05], (3, 1))
    full = model.step(s0, u, 0.05, np.ones(3))
    part = model.step(s0, u, 0.05, np.array([0.0, 0.5, 1.0]))
    np.testing.assert_array_equal(part.state[0], s0[0])
    np.testing.assert_allclose(part.state[2], full.state[2])
    assert part.inputs[0, 0] == 0.0
    inp, vel, _ = model.command(s0, u)
    inp_f, vel_f, _ = model.command(s0, u, np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(vel_f, vel * np.array([0.0, 0.5, 1.0])[:, None], atol=1e-15)
    np.testing.assert_allclose(inp_f[:, 0], inp[:, 0] * np.array([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(inp_f[1:, 1], inp[1:, 1])       # the steering is not scaled


# --------------------------------------------------------------------------------------
# integration between control steps


def test_arc_is_the_exact_constant_input_unicycle():
    rng = np.random.default_rng(6)
    n, ell, t = 200, 0.15, 0.7
    state = np.column_stack([rng.normal(size=(n, 2)), rng.uniform(-math.pi, math.pi, n)])
    v = rng.uniform(-0.3, 0.3, n)
    om = rng.uniform(-2.0, 2.0, n)
    om[:5] = 0.0                                        # straight lines
    om[5:10] = 1e-12                                    # nearly straight
    out = integrate_arc(state, v, om, t, ell)
    th0 = state[:, 2]
    th1 = th0 + om * t
    axle0 = state[:, :2] - ell * np.column_stack([np.cos(th0), np.sin(th0)])
    turning = np.abs(om) > 1e-6
    r = v[turning] / om[turning]
    centre = axle0[turning] + r[:, None] * np.column_stack([-np.sin(th0[turning]),
                                                            np.cos(th0[turning])])
    axle1 = centre + r[:, None] * np.column_stack([np.sin(th1[turning]), -np.cos(th1[turning])])
    ref1 = axle1 + ell * np.column_stack([np.cos(th1[turning]), np.sin(th1[turning])])
    np.testing.assert_allclose(out[turning, :2], ref1, atol=1e-12)
    straight = ~turning
    ref_s = (axle0[straight] + (v[straight] * t)[:, None]
             * np.column_stack([np.cos(th0[straight]), np.sin(th0[straight])])
             + ell * np.column_stack([np.cos(th1[straight]), np.sin(th1[straight])]))
    np.testing.assert_allclose(out[straight, :2], ref_s, atol=1e-12)
    np.testing.assert_allclose(out[:, 2], th1, atol=1e-15)


def test_arc_agrees_with_an_ode_solver():
    rng = np.random.default_rng(7)
    ell = 0.2
    for _ in range(5):
        x0 = np.array([*rng.normal(size=2), rng.uniform(-3, 3)])
        v, om = rng.uniform(-0.3, 0.3), rng.uniform(-2, 2)

        def f(_t, x, v=v, om=om):
            return [v * np.cos(x[2]) - ell * om * np.sin(x[2]),
                    v * np.sin(x[2]) + ell * om * np.cos(x[2]), om]

        sol = solve_ivp(f, (0, 2.0), x0, rtol=1e-12, atol=1e-12)
        out = integrate_arc(x0[None], np.array([v]), np.array([om]), 2.0, ell)[0]
        np.testing.assert_allclose(out, sol.y[:, -1], atol=1e-9)


@pytest.mark.parametrize("model", [qf.Unicycle(max_turn_rate=0.5), qf.CarLike()],
                         ids=["unicycle", "car"])
def test_one_substep_is_the_arc_of_the_linearised_inputs(model):
    rng = np.random.default_rng(9)
    n, dt = 500, 0.05
    state = np.column_stack([rng.normal(size=(n, 2)), rng.uniform(-math.pi, math.pi, n)])
    u = rng.uniform(-0.3, 0.3, (n, 2))
    f = rng.choice([0.0, 0.5, 1.0], n)
    coarse = dataclasses.replace(model, substep=dt)
    st = coarse.step(state, u, dt, f)
    vel, om, inputs, limited = coarse.linearise(state[:, 2], u)
    np.testing.assert_allclose(st.state, integrate_arc(state, vel * f, om * f, dt,
                                                       coarse.reference_distance), atol=1e-12)
    assert st.limited.tolist() == limited.tolist() and limited.any() and not limited.all()


def _continuous_unicycle(state, u, t, ell):
    """Exact closed loop of the continuous linearisation with u held (no limit binding).

    The reference point moves at u; φ = θ − ψ (ψ the direction of u) obeys
    φ̇ = −(|u|/ell) sin φ, so tan(φ/2) = tan(φ0/2)·exp(−|u| t / ell).
    """
    s = np.linalg.norm(u, axis=1)
    psi = np.arctan2(u[:, 1], u[:, 0])
    phi0 = np.angle(np.exp(1j * (state[:, 2] - psi)))
    phi = 2 * np.arctan(np.tan(phi0 / 2) * np.exp(-s * t / ell))
    return state[:, :2] + u * t, psi + phi


def test_substeps_converge_to_the_continuous_linearisation():
    rng = np.random.default_rng(8)
    n, ell, dt = 300, 0.15, 0.2
    u = rng.uniform(-0.14, 0.14, (n, 2))
    state = np.column_stack([rng.normal(size=(n, 2)), rng.uniform(-math.pi, math.pi, n)])
    psi = np.arctan2(u[:, 1], u[:, 0])
    state[:, 2] = psi + rng.uniform(-1.4, 1.4, n)       # |φ0| < π/2: ω decreases
    p_ref, th_ref = _continuous_unicycle(state, u, dt, ell)
    s = np.linalg.norm(u, axis=1)
    errs = []
    for h in (0.02, 0.005, 0.00125):
        model = qf.Unicycle(reference_distance=ell, max_speed=1.0, max_turn_rate=math.inf,
                            substep=h)
        st = model.step(state, u, dt, np.ones(n))
        assert not st.limited.any()
        e = np.linalg.norm(st.state[:, :2] - p_ref, axis=1)
        # per sub-step the velocity turns by at most |ω|τ from u: |Δp| <= |u|²/ell · h²/2
        assert (e <= s**2 / ell * h * dt / 2 + 1e-15).all()
        errs.append(max(e.max(), np.abs(np.angle(np.exp(1j * (st.state[:, 2] - th_ref)))).max()))
    assert errs[1] < errs[0] / 2 and errs[2] < errs[1] / 2


def test_coarse_period_is_integrated_not_stepped_once():
    """With a coarse dt the step still follows the continuous closed loop; one Euler step
    of the heading, or one arc with the inputs held for the whole period, would not."""
    ell, dt = 0.15, 1.0
    state = np.array([[0.0, 0.0, 0.0]])
    u = np.array([[0.0, 0.15]])                          # perpendicular to the heading
    model = qf.Unicycle(reference_distance=ell, max_speed=1.0, max_turn_rate=math.inf)
    st = model.step(state, u, dt, np.ones(1))
    p_ref, th_ref = _continuous_unicycle(state, u, dt, ell)
    err_p = np.linalg.norm(st.state[0, :2] - p_ref[0])
    err_th = abs(st.state[0, 2] - th_ref[0])
    euler_th = abs(dt * 0.15 / ell - th_ref[0])
    held = integrate_arc(state, np.array([0.0]), np.array([0.15 / ell]), dt, ell)
    held_p = np.linalg.norm(held[0, :2] - p_ref[0])
    assert err_p < held_p / 20 and err_th < euler_th / 20


# --------------------------------------------------------------------------------------
# in a run


def test_car_run_records_headings_and_inputs():
    sc = qf.scenarios.paper_fig1(robot=qf.CarLike(), duration=8.0,
                                 headings={r: 0.0 for r in ("R1", "R2", "R3", "R4", "R5")})
    res = qf.simulate(sc, qf.ClosedFormSwitching(gain=1.0))
    assert res.headings is not None and res.headings.shape == (len(res.t), 5)
    np.testing.assert_array_equal(res.headings[0], 0.0)
    assert res.meta["input_names"] == ["v", "steering"]
    assert (np.abs(res.inputs[..., 1]) <= 0.6 + 1e-12).all()
    assert res.limited.any()                             # it had to turn towards (4, 6)
    assert np.ptp(res.headings[:, 2]) > 0.5


def test_paper_line_robot_names():
    car = qf.scenarios.paper_line(robot="car")
    assert isinstance(car.robot, qf.CarLike)
    assert car.robot.wheelbase == 0.3 and car.robot.reference_distance == 0.15
    np.testing.assert_allclose(car.initial_headings(), math.pi / 2)
    uni = qf.scenarios.paper_line(robot="unicycle", max_speed=0.3)
    assert isinstance(uni.robot, qf.Unicycle) and uni.robot.max_speed == 0.3
    own = qf.scenarios.paper_line(robot=qf.Unicycle(0.1), headings={"R1": 1.0})
    assert own.initial_headings().tolist() == [1.0, 0.0, 0.0]
    assert qf.scenarios.paper_line().headings is None
    with pytest.raises(qf.QPFormationError, match="robot 'boat'"):
        qf.scenarios.paper_line(robot="boat")


def test_to_dict():
    assert qf.CarLike().to_dict()["type"] == "CarLike"
    assert qf.Unicycle(max_turn_rate=math.inf).to_dict()["max_turn_rate"] is None


# --------------------------------------------------------------------------------------
# bad input


@pytest.mark.parametrize("make, field", [
    (lambda: qf.Unicycle(reference_distance=0.0), "Unicycle.reference_distance"),
    (lambda: qf.Unicycle(reference_distance=-0.1), "Unicycle.reference_distance"),
    (lambda: qf.Unicycle(max_turn_rate=0.0), "Unicycle.max_turn_rate"),
    (lambda: qf.Unicycle(max_speed=float("nan")), "Unicycle.max_speed"),
    (lambda: qf.Unicycle(substep=0.0), "Unicycle.substep"),
    (lambda: qf.CarLike(wheelbase=0.0), "CarLike.wheelbase"),
    (lambda: qf.CarLike(wheelbase=-1.0), "CarLike.wheelbase"),
    (lambda: qf.CarLike(reference_distance=0.0), "CarLike.reference_distance"),
    (lambda: qf.CarLike(max_steering_angle=0.0), "CarLike.max_steering_angle"),
    (lambda: qf.CarLike(max_steering_angle=math.pi / 2), "CarLike.max_steering_angle"),
    (lambda: qf.CarLike(max_steering_angle=-0.3), "CarLike.max_steering_angle"),
    (lambda: qf.CarLike(max_steering_angle=2.0), "CarLike.max_steering_angle"),
])
def test_bad_model_parameters(make, field):
    with pytest.raises(qf.QPFormationError, match=field) as exc:
        make()
    assert isinstance(exc.value, ValueError)


def test_wrong_type_parameter():
    with pytest.raises(qf.QPFormationError, match="CarLike.wheelbase") as exc:
        qf.CarLike(wheelbase="long")  # type: ignore[arg-type]
    assert isinstance(exc.value, TypeError)


def test_nan_heading_rejected():
    with pytest.raises(qf.QPFormationError, match=r"headings\['R2'\]") as exc:
        qf.scenarios.paper_line(robot="car", headings={"R1": 0.0, "R2": float("nan")})
    assert isinstance(exc.value, ValueError)


@pytest.mark.parametrize("model", [qf.SingleIntegrator, qf.Unicycle, qf.CarLike])
def test_state_and_input_names_belong_to_the_model_not_its_arguments(model) -> None:
    names = model.state_names
    with pytest.raises(TypeError, match="state_names"):
        model(state_names=("a", "b", "c"))
    assert model().state_names == names and model().input_names == model.input_names
