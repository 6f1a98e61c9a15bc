"""Every QP backend against the exact one, and the backend registry."""

from __future__ import annotations

import builtins
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from support.qp_problems import BACKENDS, KNOWN, bounded, installed, make_problem, random_problem

import qpformation as qf
from qpformation.qp import exact
from qpformation.qp.backends import make_backend


def backend_param(name):
    return pytest.param(name, marks=pytest.mark.skipif(
        not installed(name), reason=f"QP backend {name!r} is not installed"), id=name)


ALL = [backend_param(b) for b in BACKENDS]


@pytest.mark.parametrize("backend", ALL)
@pytest.mark.parametrize("name,problem,expected", KNOWN, ids=[k[0] for k in KNOWN])
def test_known_answers(backend, name, problem, expected):
    res = qf.qp.solve(problem, backend, on_infeasible="none")
    assert res.found and res.status == qf.qp.QPStatus.OPTIMAL
    np.testing.assert_allclose(res.x, expected, atol=1e-7)
    assert res.kkt_residual() < 1e-6


@pytest.mark.parametrize("backend", ALL)
def test_backends_agree_with_exact_on_random_instances(backend):
    """≥ 1,000 seeded instances: same optimum as exact within 1e-6, KKT residuals < 1e-6.

    Each instance gets a fresh backend, so that its verdict depends on its seed alone
    (a backend that warm-starts would otherwise start from whichever instance Hypothesis
    drew before, and the draws depend on the modules loaded).
    """
    worst = {"dx": 0.0, "kkt": 0.0}

    @settings(max_examples=1000, derandomize=True, deadline=None, database=None,
              suppress_health_check=list(HealthCheck))
    @given(st.integers(min_value=0, max_value=2**63 - 1))
    def check(seed):
        prob = random_problem(np.random.default_rng(seed))
        ref = qf.qp.solve(prob, "exact", on_infeasible="none")
        assert ref.found, "random problems are feasible by construction"
        assert ref.kkt_residual() < 1e-9
        res = qf.qp.solve_with(make_backend(backend), prob, on_infeasible="none")
        assert res.found
        dx = float(np.max(np.abs(res.x - ref.x)))
        kkt = res.kkt_residual()
        worst["dx"] = max(worst["dx"], dx)
        worst["kkt"] = max(worst["kkt"], kkt)
        assert dx < 1e-6, f"{backend}: optimum {res.x} vs exact {ref.x}"
        assert kkt < 1e-6, f"{backend}: KKT residual {kkt}"

    check()
    print(f"{backend}: worst |x − x_exact| = {worst['dx']:.2e}, worst KKT = {worst['kkt']:.2e}")


def test_exact_batch_matches_single():
    rng = np.random.default_rng(7)
    probs = [random_problem(rng) for _ in range(300)]
    R = max(p.rows for p in probs)
    k = len(probs)
    P = np.stack([p.P for p in probs])
    q = np.stack([p.q for p in probs])
    A = np.zeros((k, R, 2))
    b = np.ones((k, R))
    for j, p in enumerate(probs):
        A[j, :p.rows], b[j, :p.rows] = p.A, p.b
    x, z, found = exact.solve_batch(P, q, A, b)
    assert found.all()
    for j, p in enumerate(probs):
        xs, zs, ok = exact.solve_single(p.P, p.q, p.A, p.b)
        assert ok
        np.testing.assert_allclose(x[j], xs, atol=1e-12)
        assert np.all(z[j, p.rows:] == 0)


def test_projection_fast_path_matches_single():
    # P = I problems (the filter's own), padded to one width, rows in shuffled slots:
    # the vectorised projection (one-row and vertex stages) against the pure-Python solve
    rng = np.random.default_rng(11)
    probs = [p for p in (random_problem(rng) for _ in range(1500))
             if np.array_equal(p.P, np.eye(2))]
    R = max(p.rows for p in probs) + 1
    k = len(probs)
    gx, gy, h = np.zeros((k, R)), np.zeros((k, R)), np.ones((k, R))
    slots = []
    for j, p in enumerate(probs):
        s = rng.permutation(R)[:p.rows]
        gx[j, s], gy[j, s], h[j, s] = p.A[:, 0], p.A[:, 1], p.b
        slots.append(s)
    u0 = -np.stack([p.q for p in probs])
    x, z, found = exact.project_xy(u0, gx, gy, h)
    vertices = 0
    for j, p in enumerate(probs):
        xs, zs, ok = exact.solve_single(p.P, p.q, p.A, p.b)
        assert ok and found[j]
        np.testing.assert_allclose(x[j], xs, atol=1e-12)
        zj = z[j, slots[j]]                    # duals: KKT (several may fit a vertex)
        assert np.all(zj >= 0) and np.all(np.delete(z[j], slots[j]) == 0)
        np.testing.assert_allclose(p.A.T @ zj, u0[j] - x[j], atol=1e-9)
        assert np.all(zj * (p.A @ x[j] - p.b) > -1e-9)
        if np.count_nonzero(np.abs(p.A @ xs - p.b) < 1e-9) <= 2:   # unique duals
            np.testing.assert_allclose(zj, zs, atol=1e-9)
        vertices += int(np.count_nonzero(np.asarray(zs) > 1e-12) == 2)
    assert vertices > len(probs) // 4          # the vertex stage is exercised (655)


def test_solve_many_with_a_hessian_matches_single(monkeypatch):
    # a Hessian P (relaxed positivity: I + w â âᵀ, w up to 1e4, or a random SPD
    # matrix): the projection after v = Lᵀu gives the pure-Python solve's optimum
    rng = np.random.default_rng(5)
    probs = [random_problem(rng) for _ in range(600)]
    R = max(p.rows for p in probs) + 1
    k = len(probs)
    gx, gy, h = np.zeros((k, R)), np.zeros((k, R)), np.ones((k, R))
    P = np.empty((k, 2, 2))
    for j, p in enumerate(probs):
        gx[j, :p.rows], gy[j, :p.rows], h[j, :p.rows] = p.A[:, 0], p.A[:, 1], p.b
        B = rng.normal(size=(2, 2))
        P[j] = p.P if not np.array_equal(p.P, np.eye(2)) else B @ B.T + 0.1 * np.eye(2)
    u0 = -np.stack([p.q for p in probs])
    fallback = []
    general = exact.solve_batch
    monkeypatch.setattr(exact, "solve_batch", lambda *a: fallback.append(a) or general(*a))
    x, z, found = exact.solve_many(P, u0, gx, gy, h)
    assert found.all() and not fallback        # every optimum from the projection
    for j, p in enumerate(probs):
        xs, zs, ok = exact.solve_single(P[j], p.q, p.A, p.b)
        assert ok
        np.testing.assert_allclose(x[j], xs, atol=1e-9 * (1 + np.abs(xs).max()))
        zj = z[j, :p.rows]                     # stationarity: P x − u0 + Aᵀz = 0
        assert np.all(zj >= 0)
        np.testing.assert_allclose(P[j] @ x[j] - u0[j] + p.A.T @ zj, 0.0,
                                   atol=1e-7 * (1 + np.abs(zj).max(initial=0.0)))


@pytest.mark.parametrize("backend", ALL)
def test_infeasible_is_reported(backend):
    # x ≤ −1 and −x ≤ −1 (x ≥ 1)
    prob = make_problem([0.0, 0.0], [[1.0, 0.0], [-1.0, 0.0]], [-1.0, -1.0])
    res = qf.qp.solve(prob, backend, on_infeasible="none")
    assert not res.found and res.status == qf.qp.QPStatus.INFEASIBLE and res.x is None


@pytest.mark.parametrize("backend", ALL)
def test_positivity_relaxed_first(backend):
    # rate row u_y ≤ −0.1 against positivity −u_y ≤ 0: the slack gives u_y = −0.1
    prob = bounded([0.0, 1.0], [[0.0, 1.0], [0.0, -1.0]], [-0.1, 0.0], 0.2,
                    kinds=[qf.qp.RowKind.CONSTRAINT, qf.qp.RowKind.POSITIVITY])
    res = qf.qp.solve(prob, backend, on_infeasible="raise")
    assert res.status == qf.qp.QPStatus.RELAXED_POSITIVITY and res.relaxed == "positivity"
    assert res.solved.rows == prob.rows - 1
    np.testing.assert_allclose(res.x, [0.0, -0.1], atol=1e-7)
    assert res.kkt_residual() < 1e-6


@pytest.mark.parametrize("backend", ALL)
def test_rates_relaxed_then_raise_and_stop(backend):
    # the box (0.2) cannot reach the rate x ≤ −0.5
    prob = bounded([1.0, 0.0], [[1.0, 0.0]], [-0.5], 0.2)
    res = qf.qp.solve(prob, backend, on_infeasible="relax")
    assert res.relaxed == "rates" and res.status == qf.qp.QPStatus.RELAXED_RATES
    np.testing.assert_allclose(res.x, [0.0, 0.0], atol=1e-7)
    with pytest.raises(qf.InfeasibleQP) as err:
        qf.qp.solve(prob, backend, on_infeasible="raise")
    assert err.value.robot == "R0" and "c0" in err.value.rows
    assert "R0" in str(err.value) and "c0" in str(err.value)
    stop = qf.qp.solve(prob, backend, on_infeasible="stop")
    assert stop.status == qf.qp.QPStatus.STOPPED and not stop.found
    np.testing.assert_array_equal(stop.x, [0.0, 0.0])


def test_available_backends_and_names():
    names = qf.qp.available_backends()
    assert names[0] == "exact"
    full = qf.qp.available_backends(solvers=True)
    assert set(names) <= set(full)
    assert "qpsolvers:proxqp" not in full
    with pytest.raises(qf.InvalidInputError, match="unknown QP backend 'nope'"):
        qf.qp.solve(KNOWN[0][1], "nope")
    with pytest.raises(qf.InvalidInputError, match="takes no solver"):
        make_backend("osqp", "daqp")
    with pytest.raises(qf.InvalidInputError, match="on_infeasible"):
        qf.qp.solve(KNOWN[0][1], on_infeasible="ignore")
    with pytest.raises(qf.InvalidInputError, match="QPProblem"):
        qf.qp.solve("not a problem")


@pytest.mark.skipif(not installed("qpsolvers"), reason="qpsolvers is not installed")
def test_proxqp_refused_with_reason():
    with pytest.raises(qf.InvalidInputError, match="ProxQP.*refused"):
        make_backend("qpsolvers", "proxqp")
    with pytest.raises(qf.errors.BackendNotAvailable, match="not installed"):
        make_backend("qpsolvers", "no_such_solver")


def test_missing_backend_raises_backend_not_available(monkeypatch):
    import sys
    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "osqp" or name.startswith("osqp."):
            raise ImportError("No module named 'osqp'")
        return real_import(name, *args, **kwargs)

    monkeypatch.delitem(sys.modules, "qpformation.qp.osqp_", raising=False)
    monkeypatch.delitem(sys.modules, "osqp", raising=False)
    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(qf.errors.BackendNotAvailable, match="'osqp' is not available"):
        make_backend("osqp")
    assert "osqp" not in qf.qp.available_backends()
    with pytest.raises(ImportError):  # BackendNotAvailable is an ImportError too
        qf.QPSafetyFilter(backend="osqp")


class _Broken:
    name = "broken"

    def solve(self, P, q, A, b, key=None):
        raise RuntimeError("boom")


class _NoVerdict:
    name = "no-verdict"

    def __init__(self, how):
        self.how = how

    def solve(self, P, q, A, b, key=None):
        if self.how == "nan":
            return np.full(2, np.nan), np.zeros(len(b)), qf.qp.QPStatus.OPTIMAL
        return None, None, qf.qp.QPStatus.STOPPED          # neither solved nor infeasible


@pytest.mark.parametrize("backend", [_Broken(), _NoVerdict("status"), _NoVerdict("nan")],
                         ids=["raises", "no-verdict", "nan"])
@pytest.mark.parametrize("case", range(len(KNOWN)))
def test_a_backend_that_gives_up_is_decided_exactly_and_said(backend, case):
    """No backend failure ends a step or leaks: the exact solution decides it, with a warning."""
    if hasattr(backend, "_warned_gave_up"):
        del backend._warned_gave_up
    problem = KNOWN[case][1]
    with pytest.warns(qf.QPFormationWarning, match="gave up on a robot's QP"):
        res = qf.qp.solve_with(backend, problem)
    ref = qf.qp.solve(problem, "exact")
    assert res.status in (qf.qp.QPStatus.DECIDED_EXACTLY, qf.qp.QPStatus.RELAXED_POSITIVITY,
                          qf.qp.QPStatus.RELAXED_RATES)
    np.testing.assert_allclose(res.x, ref.x, atol=1e-12)


@pytest.mark.skipif(not installed("osqp"), reason="osqp is not installed")
def test_osqp_settings_pass_through_and_default_tolerance_is_tight():
    be = make_backend("osqp")
    assert be.settings["eps_abs"] == 1e-9 and be.settings["polishing"] is True
    loose = make_backend("osqp", eps_abs=1e-3, eps_rel=1e-3, polishing=False)
    assert loose.settings["eps_abs"] == 1e-3 and loose.settings["polishing"] is False
    # checked when the backend is made, naming the setting
    with pytest.raises(qf.InvalidInputError, match="no setting 'no_such_setting'"):
        make_backend("osqp", no_such_setting=1)
    with pytest.raises(qf.InvalidInputError, match="did you mean 'eps_abs'"):
        make_backend("osqp", epsabs=1e-3)
    with pytest.raises(qf.InvalidInputError, match="OSQP rejected the settings: eps_abs must "
                                                  "be nonnegative"):
        qf.QPSafetyFilter(backend="osqp", eps_abs=-1.0)


def test_osqp_that_ends_twice_without_a_verdict_is_decided_exactly():
    """Two rows pulling a robot in nearly opposite directions (the sampled filter on the
    forest experiment: cosine −0.99999997), with the positivity row relaxed; an
    iteration limit of 1 stands for ADMM's stall there. The answer is the exact one."""
    a = np.array([[-0.44289376, 0.8965741], [0.44267633, -0.89668148]])
    b = np.array([-2.07463075e-05, -1.71770164e-05])
    phi = np.array([0.68929816, -0.72447777])
    phi /= np.linalg.norm(phi)
    P = np.eye(2) + 1e4 * np.outer(phi, phi)
    q = np.array([0.13785963, -0.14489555])
    be = make_backend("osqp", max_iter=1)
    x, z, status = be.solve(P, q, a, b, key=0)
    want, lam, found = exact.solve_single(P, q, a, b)
    assert found and status == qf.qp.QPStatus.DECIDED_EXACTLY and be.stalls == 1
    np.testing.assert_allclose(x, want, rtol=0, atol=1e-12)
    np.testing.assert_allclose(z, lam, rtol=1e-12)
    assert np.all(a @ x <= b + 1e-9)
    ok = make_backend("osqp")                                 # a verdict: no referee
    ok.solve(np.eye(2), q, a[:1], b[:1], key=0)
    assert ok.stalls == 0


def test_a_run_records_the_solves_osqp_left_to_the_exact_solution():
    # max_iter=1: every OSQP solve stalls; the run's status says so robot by robot and
    # its summary counts them, so a comparison shows what OSQP decided itself
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.errors.UnsafeStartWarning)
        sc = qf.scenarios.random_tree(8, seed=3, jitter=0.35, duration=1.0)
    res = qf.simulate(sc, qf.QPSafetyFilter(backend="osqp", max_iter=1))
    status = res.info["status"]
    decided = int(np.count_nonzero(status == qf.qp.QPStatus.DECIDED_EXACTLY))
    assert decided > 0
    assert qf.metrics.summary(res)["exact_decisions"] == decided
    clean = qf.simulate(sc, qf.QPSafetyFilter(backend="osqp"))
    assert (clean.info["status"] == qf.qp.QPStatus.OPTIMAL).any()
    assert qf.metrics.summary(clean)["exact_decisions"] == 0
    np.testing.assert_allclose(res.positions, qf.simulate(sc, qf.QPSafetyFilter()).positions,
                               atol=1e-6)


@pytest.mark.skipif(not installed("osqp"), reason="osqp is not installed")
def test_nearly_parallel_rows_are_merged_for_iterative_solvers():
    from qpformation.qp.backends import _conditioned

    gx = np.array([1.0, 1.0 + 1e-12, 0.0, 0.0, 3.0])
    gy = np.array([0.0, 1e-13, 0.0, 2.0, 0.0])
    h = np.array([0.5, 0.2, 1.0, 4.0, 3.0])
    rows, A, b = _conditioned(gx, gy, h)
    # the three rows along +x merge into the tightest (x ≤ 0.2), padding goes, y ≤ 2 stays
    assert sorted(rows.tolist()) == [1, 3]
    np.testing.assert_allclose(np.linalg.norm(A, axis=1), 1.0)
    prob = make_problem([1.0, 5.0], np.stack([gx, gy], axis=1), h)
    for backend in ("osqp", "exact"):
        res = qf.qp.solve(prob, backend, on_infeasible="none")
        np.testing.assert_allclose(res.x, [0.2, 2.0], atol=1e-7)
        assert res.kkt_residual() < 1e-6


@pytest.mark.skipif(not installed("cvxpy"), reason="cvxpy is not installed")
def test_cvxpy_problem_is_dpp_and_reused():
    be = make_backend("cvxpy")
    p1 = bounded([1.0, 0.0], [[1.0, 0.0]], [0.0], 0.2)
    p2 = bounded([0.0, 1.0], [[0.0, 1.0]], [0.05], 0.2)
    qf.qp.solve_with(be, p1)
    qf.qp.solve_with(be, p2)
    # one DPP problem serves both: 5 rows each, of which the parallel pair (the rate
    # row and the box side along it) reach the solver merged into the tighter
    assert list(be._problems) == [4]
    assert be._problems[4].problem.is_dpp()


def test_cvxpy_inaccurate_attempts_are_solved_again_without_a_warning(monkeypatch):
    """An attempt cvxpy calls inaccurate is repeated, and its warning does not reach the user."""
    import cvxpy as cp

    be = make_backend("cvxpy")
    p = bounded([1.0, 0.0], [[1.0, 0.0]], [0.0], 0.2)
    expected = qf.qp.solve_with(be, p)
    real = cp.Problem.solve
    calls = []

    def flaky(self, *args, **kwargs):
        calls.append(kwargs)
        out = real(self, *args, **kwargs)
        if len(calls) == 1:                      # the first attempt: inaccurate
            warnings.warn("Solution may be inaccurate. Try another solver.", UserWarning,
                          stacklevel=2)
            self._status = cp.OPTIMAL_INACCURATE
        return out

    monkeypatch.setattr(cp.Problem, "solve", flaky)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        got = qf.qp.solve_with(be, p)
    assert len(calls) == 2 and calls[1].get("warm_start") is False
    np.testing.assert_allclose(got.x, expected.x, atol=1e-8)
