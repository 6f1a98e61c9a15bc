"""Constraints of §IV: the range constraint, user convex constraints, regions, FD checks."""

from __future__ import annotations

import numpy as np
import pytest

import qpformation as qf
from qpformation.controllers import control_step
from qpformation.model.constraints import range_evaluate

H = 1e-6


def fd_both(constraint: qf.Constraint, qs: np.ndarray, qt: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """Central finite differences of ``g`` with respect to the source and the target."""
    def g(a: np.ndarray, b: np.ndarray) -> float:
        return float(constraint.evaluate(a[None], b[None])[0][0])
    ds, dt = np.empty(2), np.empty(2)
    for k in range(2):
        e = np.zeros(2)
        e[k] = H
        ds[k] = (g(qs + e, qt) - g(qs - e, qt)) / (2 * H)
        dt[k] = (g(qs, qt + e) - g(qs, qt - e)) / (2 * H)
    return ds, dt


def corridor(source: str, target: str, normal: tuple[float, float], width: float
             ) -> qf.ConvexConstraint:
    """Target within ``width`` [m] of the line through the source along ``normal``⊥.

    ``g = (n·(q_t − q_s))² − w²``: convex (the square of an affine function).
    """
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    return qf.ConvexConstraint(
        source, target,
        g=lambda qs, qt: float(n @ (qt - qs))**2 - width**2,
        grad_source=lambda qs, qt: -2.0 * float(n @ (qt - qs)) * n,
        grad_target=lambda qs, qt: 2.0 * float(n @ (qt - qs)) * n,
        threshold=-0.1, name="corridor")


def half_plane(source: str, target: str, normal: tuple[float, float], reach: float
               ) -> qf.ConvexConstraint:
    """Target no further than ``reach`` [m] ahead of the source along ``normal``: affine ``g``."""
    n = np.asarray(normal, dtype=float) / np.linalg.norm(normal)
    return qf.ConvexConstraint(
        source, target,
        g=lambda qs, qt: float(n @ (qt - qs)) - reach,
        grad_source=lambda qs, qt: -n, grad_target=lambda qs, qt: n,
        threshold=-0.2, name="half-plane")


@pytest.mark.parametrize("seed", range(20))
def test_range_gradients_match_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    c = qf.RangeConstraint("A", "B", radius=rng.uniform(1.0, 3.0), critical_radius=0.5)
    qs, qt = rng.normal(0, 2, 2), rng.normal(0, 2, 2)
    g, gs, gt = c.evaluate(qs[None], qt[None])
    assert g[0] == pytest.approx(np.sum((qs - qt)**2) - c.radius**2, rel=1e-12, abs=1e-12)
    ds, dt = fd_both(c, qs, qt)
    np.testing.assert_allclose(gs[0], ds, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(gt[0], dt, rtol=1e-6, atol=1e-6)
    # the paper's key observation for range constraints: ∇g^i = −∇g^j
    np.testing.assert_array_equal(gs[0], -gt[0])


@pytest.mark.parametrize("make", [corridor, half_plane], ids=["corridor", "half-plane"])
@pytest.mark.parametrize("seed", range(10))
def test_user_constraint_gradients_match_finite_differences(make, seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    c = make("A", "B", tuple(rng.normal(size=2)), 0.8)
    qs, qt = rng.normal(0, 2, 2), rng.normal(0, 2, 2)
    _, gs, gt = c.evaluate(qs[None], qt[None])
    ds, dt = fd_both(c, qs, qt)
    np.testing.assert_allclose(gs[0], ds, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(gt[0], dt, rtol=1e-6, atol=1e-6)


def test_network_evaluates_mixed_constraints_in_column_order() -> None:
    # range, corridor, range, half-plane: the network groups them by class but keeps order
    formation = qf.FormationGraph(lead="A", goal=(0.0, 5.0), edges=[
        ("A", "B", (0.0, -1.0)), ("B", "C", (0.0, -1.0))])
    cs = [qf.RangeConstraint("B", "A"), corridor("A", "B", (1.0, 0.0), 0.5),
          qf.RangeConstraint("C", "B", radius=2.0, critical_radius=1.5),
          half_plane("B", "C", (0.0, 1.0), 0.5)]
    sc = qf.Scenario(formation=formation, constraints=cs,
                     initial={"A": (0.0, 0.0), "B": (0.0, -1.0), "C": (0.0, -2.0)})
    net = sc.network
    rng = np.random.default_rng(3)
    q = rng.normal(0, 1, size=(3, 2))
    g, gs, gt = net.evaluate(q[net.source], q[net.target])
    for e, c in enumerate(cs):
        ge, gse, gte = c.evaluate(q[net.source[e]][None], q[net.target[e]][None])
        assert g[e] == ge[0]
        np.testing.assert_array_equal(gs[e], gse[0])
        np.testing.assert_array_equal(gt[e], gte[0])
        ds, dt = fd_both(c, q[net.source[e]], q[net.target[e]])
        np.testing.assert_allclose(gt[e], dt, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(gs[e], ds, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(net.delta, [c.delta for c in cs])
    np.testing.assert_array_equal(net.constraint_values(q), g)


def test_user_constraint_drives_the_unsafe_law() -> None:
    # B must stay within 0.5 m of the vertical line through A; at 0.7 m it is UNSAFE and
    # eq. 4 moves it back: u = −k ∂g/∂q_B = −k · 2(n·(q_B − q_A)) n
    formation = qf.FormationGraph(lead="A", goal=(0.0, 5.0), edges=[("A", "B", (0.0, -1.0))])
    sc = qf.Scenario(formation=formation, constraints=[corridor("A", "B", (1.0, 0.0), 0.5)],
                     initial={"A": (0.0, 0.0), "B": (0.0, -1.0)})
    out = control_step(sc, qf.ClosedFormSwitching(gain=2.0), [(0.0, 0.0), (0.7, -1.0)])
    assert out.modes[1] == qf.Mode.UNSAFE
    assert out.g[0] == pytest.approx(0.49 - 0.25)
    np.testing.assert_allclose(out.u[1], [-2.0 * 2 * 0.7, 0.0], atol=1e-12)


def test_range_delta_and_regions() -> None:
    c = qf.RangeConstraint("A", "B", radius=1.6, critical_radius=1.3)
    assert c.delta == pytest.approx(1.3**2 - 1.6**2)
    assert c.label == "A->B"
    d = c.delta
    assert qf.model.region(d - 1e-9, d) == qf.model.Region.SAFE
    assert qf.model.region(d, d) == qf.model.Region.CRITICAL
    assert qf.model.region(-1e-12, d) == qf.model.Region.CRITICAL
    assert qf.model.region(0.0, d) == qf.model.Region.UNSAFE
    np.testing.assert_allclose(c.distance(np.array([[0.0, 0.0]]), np.array([[3.0, 4.0]])), [5.0])


def test_range_evaluate_many_stacks_radii() -> None:
    cs = [qf.RangeConstraint("A", "B", radius=1.0, critical_radius=0.5),
          qf.RangeConstraint("B", "C", radius=2.0, critical_radius=1.5)]
    qs = np.array([[0.0, 0.0], [1.0, 1.0]])
    qt = np.array([[1.0, 0.0], [1.0, 4.0]])
    g, gs, gt = qf.RangeConstraint.evaluate_many(cs, qs, qt)
    np.testing.assert_allclose(g, [1.0 - 1.0, 9.0 - 4.0])
    np.testing.assert_allclose(gt, [[2.0, 0.0], [0.0, 6.0]])
    np.testing.assert_allclose(gs, -gt)
    g2, _, _ = range_evaluate(np.array([1.0, 4.0]), qs, qt)
    np.testing.assert_array_equal(g, g2)
