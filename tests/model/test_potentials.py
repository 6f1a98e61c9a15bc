"""Potentials of §III and their gradients, against central finite differences (seeded)."""

from __future__ import annotations

import numpy as np
import pytest

from qpformation.model.potentials import (
    follower_gradient,
    follower_potential,
    gradients,
    lead_gradient,
    lead_potential,
    potentials,
)

H = 1e-6


def fd(f, q: np.ndarray) -> np.ndarray:
    """Central finite-difference gradient of a scalar function of a point (2,)."""
    out = np.empty(2)
    for a in range(2):
        e = np.zeros(2)
        e[a] = H
        out[a] = (float(f(q + e)) - float(f(q - e))) / (2 * H)
    return out


@pytest.mark.parametrize("seed", range(20))
def test_lead_gradient_matches_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    q, goal = rng.normal(0, 3, 2), rng.normal(0, 3, 2)
    np.testing.assert_allclose(lead_gradient(q, goal), fd(lambda x: lead_potential(x, goal), q),
                               rtol=1e-6, atol=1e-7)
    assert lead_potential(q, goal) == pytest.approx(0.5 * np.sum((q - goal)**2), rel=1e-12)


@pytest.mark.parametrize("seed", range(20))
def test_follower_gradient_matches_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(1000 + seed)
    q, ql, off = rng.normal(0, 3, 2), rng.normal(0, 3, 2), rng.normal(0, 1, 2)
    grad = follower_gradient(q, ql, off)
    np.testing.assert_allclose(grad, fd(lambda x: follower_potential(x, ql, off), q),
                               rtol=1e-6, atol=1e-7)
    # the paper's form: q̄ = q_l − q, q̄^d = −offset, φ = ½‖q̄^d − q̄‖²
    qbar, qbar_d = ql - q, -off
    assert follower_potential(q, ql, off) == pytest.approx(0.5 * np.sum((qbar_d - qbar)**2))
    np.testing.assert_allclose(grad, qbar_d - qbar, atol=1e-12)
    # with respect to the leader the gradient is the opposite
    np.testing.assert_allclose(fd(lambda x: follower_potential(q, x, off), ql), -grad,
                               rtol=1e-6, atol=1e-7)


def test_potential_zero_only_at_setpoint() -> None:
    ql, off = np.array([1.0, 2.0]), np.array([0.0, -1.0])
    assert follower_potential(ql + off, ql, off) == 0.0
    np.testing.assert_array_equal(follower_gradient(ql + off, ql, off), [0.0, 0.0])
    assert follower_potential(ql + off + (0.01, 0.0), ql, off) > 0


def test_team_gradients_and_potentials_rows() -> None:
    rng = np.random.default_rng(7)
    n = 6
    own, leader, off = rng.normal(size=(n, 2)), rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    goal = rng.normal(size=2)
    is_lead = np.zeros(n, dtype=bool)
    is_lead[2] = True
    G = gradients(own, leader, off, goal, is_lead)
    P = potentials(own, leader, off, goal, is_lead)
    for i in range(n):
        if is_lead[i]:
            np.testing.assert_allclose(G[i], lead_gradient(own[i], goal))
            assert P[i] == pytest.approx(lead_potential(own[i], goal))
        else:
            np.testing.assert_allclose(G[i], follower_gradient(own[i], leader[i], off[i]))
            assert P[i] == pytest.approx(follower_potential(own[i], leader[i], off[i]))
