"""Sphere worlds and the navigation function of ref. [9]."""

from __future__ import annotations

import numpy as np
import pytest

import qpformation as qf

CORRIDOR = qf.SphereWorld(bounds=((0.0, 3.0), 8.0),
                          obstacles=[((-1.3, 3.0), 0.8), ((1.3, 3.0), 0.8)], name="corridor")


def _free_points(world: qf.SphereWorld, k: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    (cx, cy), r = world.bounds
    pts = rng.uniform(-r, r, size=(20 * k, 2)) + (cx, cy)
    return pts[world.clearance(pts) > 0.05][:k]


@pytest.mark.parametrize("kappa", [1.0, 2.5, qf.model.DEFAULT_KAPPA])
def test_gradient_matches_finite_differences(kappa: float) -> None:
    nf = qf.NavigationFunction(CORRIDOR, (0.0, 8.0), kappa)
    q = _free_points(CORRIDOR, 200, seed=1)
    grad = nf.gradient(q)
    h = 1e-6
    fd = np.column_stack([(nf.value(q + h * e) - nf.value(q - h * e)) / (2 * h)
                          for e in np.eye(2)])
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-8)


def _reference_gradient(nf: qf.NavigationFunction, q: np.ndarray) -> np.ndarray:
    """ref. [9]'s ∇φ term by term: ∇β = Σ_i ∇β_i Π_{j≠i} β_j with no division."""
    (c0, r0) = nf.world.bounds
    qn = (q - c0) / r0
    d = qn - (np.asarray(nf.goal) - c0) / r0
    gamma = (d * d).sum(1)
    cen = (nf.world.centers - c0) / r0
    rad = nf.world.radii / r0
    sign = np.r_[-1.0, np.ones(len(rad) - 1)]
    b = sign * (((qn[:, None] - cen[None]) ** 2).sum(-1) - rad**2)          # (k, M+1)
    grads = 2.0 * sign[None, :, None] * (qn[:, None] - cen[None])           # (k, M+1, 2)
    others = np.stack([np.prod(np.delete(b, i, axis=1), axis=1) for i in range(len(rad))], 1)
    beta = np.prod(b, axis=1)
    grad_beta = (others[:, :, None] * grads).sum(1)
    bp = np.maximum(beta, 0.0)
    k = nf.kappa
    f = (gamma**k + bp) ** (-1.0 / k - 1.0)
    return f[:, None] * (bp[:, None] * 2.0 * d - (gamma / k)[:, None] * grad_beta) / r0


def test_gradient_is_the_term_by_term_formula_everywhere() -> None:
    """Free points, points inside obstacles and outside the bounds, and points exactly
    on an obstacle's edge (where some β_i is 0 and the gradient takes the products of
    the other β_j): the one-pass gradient is ref. [9]'s formula term by term."""
    nf = qf.NavigationFunction(CORRIDOR, (0.0, 8.0))
    rng = np.random.default_rng(3)
    (cx, cy), r = CORRIDOR.bounds
    q = rng.uniform(-1.2 * r, 1.2 * r, size=(500, 2)) + (cx, cy)
    ang = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    rim = np.vstack([np.asarray(c) + rad * np.column_stack([np.cos(ang), np.sin(ang)])
                     for c, rad in CORRIDOR.obstacles])
    rim = np.vstack([rim, [[2.1, 3.0], [-2.1, 3.0], [0.5, 3.0]]])
    pts = np.vstack([q, rim])
    ref = _reference_gradient(nf, pts)
    got = nf.gradient(pts)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got, ref, rtol=1e-7, atol=1e-12 * np.abs(ref).max())
    aug, _, _ = nf._betas(pts)
    assert ((nf._coef @ aug) == 0.0).any()           # the exact-zero path was taken


def test_many_worlds_at_once_are_each_world_alone() -> None:
    """gradients_of_many: one point in each of several worlds (a batch's leads) is each
    world's gradient, and bit for bit the same whatever worlds are stacked with it."""
    rng = np.random.default_rng(4)
    worlds = [CORRIDOR, qf.SphereWorld(((0.0, 0.0), 5.0), [], name="empty"),
              qf.SphereWorld(((2.0, -1.0), 9.0), [((0.0, 0.0), 0.5), ((3.0, 1.0), 1.0),
                                                  ((-3.0, -4.0), 0.7)], name="three")]
    goals = [(0.0, 8.0), (1.0, 1.0), (5.0, 3.0)]
    navs = tuple(qf.NavigationFunction(w, g, k) for w, g, k in zip(worlds, goals, [6, 2, 9]))
    for _ in range(50):
        q = np.array([_free_points(w, 1, int(rng.integers(1 << 30)))[0] for w in worlds])
        many = qf.model.world.gradients_of_many(navs, q)
        alone = np.array([nf.gradient(p) for nf, p in zip(navs, q)])
        np.testing.assert_allclose(many, alone, rtol=1e-10, atol=1e-14)
        for k in range(3):
            mixed = navs[k:] + navs[:k]
            again = qf.model.world.gradients_of_many(mixed, np.roll(q, -k, axis=0))
            assert np.array_equal(again[0], many[k])
            assert np.array_equal(qf.model.world.gradients_of_many(navs[k:k + 1], q[k:k + 1])[0],
                                  many[k])
    edge = np.array([[2.1, 3.0], [1.0, 1.0], [0.5, 0.0]])     # on an obstacle: β_i = 0
    np.testing.assert_allclose(qf.model.world.gradients_of_many(navs, edge),
                               [nf.gradient(p) for nf, p in zip(navs, edge)], rtol=1e-10)


def test_value_is_zero_at_goal_and_one_on_the_boundary() -> None:
    nf = qf.NavigationFunction(CORRIDOR, (0.0, 8.0))
    assert nf.value(np.array([[0.0, 8.0]]))[0] == 0.0
    edge = np.array([[1.3 + 0.8, 3.0], [0.0, 3.0 - 8.0], [-2.1, 3.0]])
    np.testing.assert_allclose(nf.value(edge), 1.0, atol=1e-12)
    inside = _free_points(CORRIDOR, 100, seed=2)
    assert np.all((nf.value(inside) >= 0) & (nf.value(inside) < 1))


def test_single_point_shapes() -> None:
    nf = qf.NavigationFunction(CORRIDOR, (0.0, 8.0))
    assert nf.gradient(np.array([1.0, 1.0])).shape == (2,)
    assert nf.gradient(np.zeros((3, 2))).shape == (3, 2)
    with pytest.raises(qf.InvalidInputError, match="shape"):
        nf.value(np.zeros((3, 3)))


def test_default_kappa_is_adequate_on_the_shipped_world() -> None:
    qf.NavigationFunction(CORRIDOR, (0.0, 8.0)).check()
    assert qf.model.smallest_kappa(CORRIDOR, (0.0, 8.0)) <= qf.model.DEFAULT_KAPPA


def test_too_small_kappa_is_named() -> None:
    world = qf.SphereWorld(bounds=((0.0, 0.0), 10.0),
                           obstacles=[((-2.0, 3.0), 1.2), ((2.0, 3.0), 1.2)], name="wide")
    nf = qf.NavigationFunction(world, (0.0, 8.0), kappa=1.0)
    assert len(nf.spurious_minima())
    with pytest.raises(qf.errors.NavigationFunctionError, match="'wide'.*kappa = 1 is too small"):
        nf.check()
    k = qf.model.smallest_kappa(world, (0.0, 8.0))
    assert k > 1.0
    qf.NavigationFunction(world, (0.0, 8.0), k).check()


def test_negative_gradient_descends_to_the_goal() -> None:
    nf = qf.NavigationFunction(CORRIDOR, (0.0, 8.0))
    q = np.array([[0.2, -2.0], [-3.0, 0.0], [3.0, 1.0]])
    for _ in range(4000):
        g = nf.gradient(q)
        step = 0.02 * g / np.maximum(np.linalg.norm(g, axis=1, keepdims=True), 1e-12)
        q = q - np.where(np.linalg.norm(g, axis=1, keepdims=True) > 1e-9, step, 0.0)
        assert np.all(CORRIDOR.is_free(q))
    assert np.all(np.linalg.norm(q - (0.0, 8.0), axis=1) < 0.05)


@pytest.mark.parametrize("kwargs, match", [
    ({"bounds": ((0, 0), 5), "obstacles": [((4.5, 0), 1)]}, "obstacle 0 .*not strictly inside"),
    ({"bounds": ((0, 0), 5), "obstacles": [((0, 0), 1), ((1.5, 0), 1)]},
     "obstacles 0 and 1 overlap"),
    ({"bounds": ((0, 0), -5)}, "bounds radius must be > 0"),
    ({"bounds": ((0, 0), 5), "obstacles": [((0, 0), 0)]}, "obstacle 0 radius"),
])
def test_bad_worlds_are_named(kwargs: dict, match: str) -> None:
    with pytest.raises(qf.InvalidInputError, match=match):
        qf.SphereWorld(name="w", **kwargs)


def test_bad_goal_and_kappa_are_named() -> None:
    with pytest.raises(qf.InvalidInputError, match="'corridor'.*goal .* not in the free space"):
        qf.NavigationFunction(CORRIDOR, (1.3, 3.0))
    with pytest.raises(qf.InvalidInputError, match="'corridor': kappa must be > 0"):
        qf.NavigationFunction(CORRIDOR, (0.0, 8.0), kappa=0.0)
    with pytest.raises(qf.errors.InvalidTypeError, match="SphereWorld"):
        qf.NavigationFunction("corridor", (0.0, 8.0))  # type: ignore[arg-type]


# --- the lead's potential in a sphere world --------------------------------------------

from qpformation.controllers import perfect_views  # noqa: E402
from qpformation.laws import team_terms  # noqa: E402

BLOCKED = qf.SphereWorld(bounds=((0.0, 3.0), 6.0), obstacles=[((0.0, 3.0), 0.8)],
                         name="blocked")


def _lead_alone(world: object, **kw: object) -> qf.Scenario:
    formation = qf.FormationGraph(lead="R1", goal=(0.0, 6.0), edges=[("R1", "R2", (0.0, -1.0))])
    return qf.Scenario(formation=formation, constraints=qf.ConstraintGraph([]),
                       initial={"R1": (0.05, 0.0), "R2": (0.05, -1.0)}, world=world,
                       duration=120.0, **kw)


def test_team_terms_use_the_navigation_function_for_the_lead_only() -> None:
    sc = _lead_alone(BLOCKED)
    net = sc.network
    nf = net.navigation[0]
    q = np.array([[1.0, 1.5], [2.0, 0.0]])
    terms = team_terms(net, perfect_views(net, q), gain=2.0)
    np.testing.assert_allclose(terms.grad_phi[0], nf.scale * nf.gradient(q[0]))
    np.testing.assert_allclose(terms.grad_phi[1], q[1] - (q[0] + (0.0, -1.0)))
    np.testing.assert_allclose(terms.u_nom, -2.0 * terms.grad_phi)
    free = team_terms(_lead_alone(None).network, perfect_views(net, q), gain=2.0)
    assert not np.allclose(free.grad_phi[0], terms.grad_phi[0])


def test_scale_matches_the_quadratic_potential_at_the_goal() -> None:
    nf = qf.NavigationFunction(BLOCKED, (0.0, 6.0))
    near = np.array([[0.0, 6.0]]) + 1e-3 * np.array([[1.0, 0.0], [0.0, -1.0], [0.6, 0.8]])
    np.testing.assert_allclose(nf.scale * nf.gradient(near), near - (0.0, 6.0), atol=2e-5)


@pytest.mark.parametrize("controller", [
    qf.ClosedFormSwitching(gain=1.0),
    qf.QPSafetyFilter(gain=1.0, backend="exact"),
    qf.QPSafetyFilter(gain=1.0, backend="exact", safety="sampled"),
], ids=["closed-form", "qp-paper", "qp-sampled"])
def test_every_law_takes_the_lead_around_an_obstacle(controller: qf.controllers.Controller) -> None:
    sc = _lead_alone(BLOCKED)
    res = qf.simulate(sc, controller)
    lead = res.positions[:, 0]
    assert np.all(BLOCKED.is_free(lead))                      # the straight line is blocked
    assert np.linalg.norm(lead[-1] - (0.0, 6.0)) < 0.05
    free = qf.simulate(_lead_alone(None), controller).positions[:, 0]
    assert not np.all(BLOCKED.is_free(free))                   # the quadratic φ goes through


def test_scenario_world_bad_input_is_named() -> None:
    with pytest.raises(qf.InvalidInputError, match="robot 'R2' starts .* world 'blocked'"):
        formation = qf.FormationGraph(lead="R1", goal=(0.0, 6.0),
                                      edges=[("R1", "R2", (0.0, -1.0))])
        qf.Scenario(formation=formation, constraints=[], world=BLOCKED,
                    initial={"R1": (0.0, 0.0), "R2": (0.0, 3.2)})
    with pytest.raises(qf.InvalidInputError, match="'blocked'.*goal .* not in the free space"):
        formation = qf.FormationGraph(lead="R1", goal=(0.0, 3.0), edges=[])
        qf.Scenario(formation=formation, constraints=[], world=BLOCKED,
                    initial={"R1": (0.0, 0.0)})
    with pytest.raises(qf.InvalidInputError, match="goal .* is not the formation's goal"):
        _lead_alone(qf.NavigationFunction(BLOCKED, (1.0, 6.0)))
    with pytest.raises(qf.errors.InvalidTypeError, match="Scenario.world must be a SphereWorld"):
        _lead_alone("blocked")
    wide = qf.SphereWorld(bounds=((0.0, 0.0), 10.0),
                          obstacles=[((-2.0, 3.0), 1.2), ((2.0, 3.0), 1.2)], name="wide")
    with pytest.raises(qf.errors.NavigationFunctionError, match="'wide'.*too small"):
        formation = qf.FormationGraph(lead="R1", goal=(0.0, 8.0), edges=[])
        qf.Scenario(formation=formation, constraints=[], initial={"R1": (0.0, 0.0)},
                    world=qf.NavigationFunction(wide, (0.0, 8.0), kappa=1.0))


def test_replace_and_to_dict_keep_the_world() -> None:
    sc = _lead_alone(BLOCKED)
    assert sc.replace(duration=10.0).network.navigation[0].world == BLOCKED
    d = sc.to_dict()["world"]
    assert d["name"] == "blocked" and d["kappa"] == qf.model.DEFAULT_KAPPA
    assert "world" not in _lead_alone(None).to_dict()


def test_batch_runs_as_lone_runs_in_a_world() -> None:
    scs = [_lead_alone(BLOCKED, dt=0.05).replace(duration=20.0),
           _lead_alone(None).replace(duration=20.0)]
    ctrl = qf.ClosedFormSwitching(gain=1.0)
    for lone, batched in zip([qf.simulate(s, ctrl) for s in scs], qf.simulate_batch(scs, ctrl)):
        np.testing.assert_allclose(batched.positions, lone.positions, atol=1e-12)
