"""simulate_batch: every result equals its lone run; grouping, chunks and bad input."""

from __future__ import annotations

import dataclasses
import tracemalloc
import warnings

import numpy as np
import pytest
from support.runs import CONTROLLERS, QP, assert_same, noisy, replaced, sweep, tree

import qpformation as qf
import qpformation.model.network
from qpformation.model.network import Network
from qpformation.model.views import Views
from qpformation.sim import batch as qb


@pytest.mark.parametrize("name", sorted(CONTROLLERS))
def test_every_result_equals_its_lone_run(name: str) -> None:
    scs = sweep()
    seeds = [7 * k + 3 for k in range(len(scs))]
    make = CONTROLLERS[name]
    # small chunks: several chunks, each with several durations and sensing seeds
    results = qf.simulate_batch(scs, make(), seeds=seeds, batch_size=4)
    assert len(results) == len(scs)
    modes = np.concatenate([r.modes.ravel() for r in results])
    assert (modes == qf.Mode.CRITICAL).any() and (modes == qf.Mode.UNSAFE).any()
    for sc, seed, res in zip(scs, seeds, results):
        assert res.meta["seed"] == seed
        assert len(res.t) == sc.steps + 1
        assert_same(res, qf.simulate(sc, make(), seed=seed))


def test_the_relaxation_ladder_is_the_same_in_a_batch() -> None:
    scs = sweep(12)
    make = CONTROLLERS["qp-exact-estimate"]
    results = qf.simulate_batch(scs, make())
    status = np.concatenate([r.info["status"].ravel() for r in results])
    # some robot's QP was relaxed in the union, while the others were solved as built
    assert (status >= qf.qp.QPStatus.RELAXED_POSITIVITY).any()
    assert (status == qf.qp.QPStatus.OPTIMAL).any()
    for sc, res in zip(scs, results):
        assert_same(res, qf.simulate(sc, make()))


def test_osqp_filter_keeps_one_warm_started_solver_per_robot() -> None:
    pytest.importorskip("osqp")
    scs = [tree(k, n, 1.5) for k, n in enumerate((4, 9, 6))]
    results = qf.simulate_batch(scs, qf.QPSafetyFilter(backend="osqp"))
    assert sum(int((r.modes > 0).sum()) for r in results) > 0
    for sc, res in zip(scs, results):
        assert_same(res, qf.simulate(sc, qf.QPSafetyFilter(backend="osqp")))


def test_many_qp_robots_in_one_step_take_the_split_solve_and_agree() -> None:
    # the union has more QP robots per step than the filter's split threshold
    scs = [tree(k, 30, 0.2, jitter=0.6) for k in range(60)]
    results = qf.simulate_batch(scs, qf.QPSafetyFilter())
    from qpformation.qp.exact import SPLIT_MIN
    assert sum(int((r.modes[0] > 0).sum()) for r in results) >= SPLIT_MIN
    assert all(int((r.modes > 0).sum(axis=1).max()) < SPLIT_MIN for r in results)
    for sc, res in zip(scs, results):
        assert_same(res, qf.simulate(sc, qf.QPSafetyFilter()))


@pytest.mark.parametrize("robot", [qf.CarLike(), qf.Unicycle()], ids=["car", "unicycle"])
def test_models_with_headings(robot) -> None:
    scs = [tree(k, n, 2.0, robot=robot,
                 headings={f"R{i}": 0.4 * i - 1.0 for i in range(n)})
           for k, n in enumerate((3, 8, 5))]
    results = qf.simulate_batch(scs, qf.ClosedFormSwitching())
    for sc, res in zip(scs, results):
        assert_same(res, qf.simulate(sc, qf.ClosedFormSwitching()))


def test_shared_sensor_with_sensing_faults() -> None:
    # perfect and exact sensing share one sensor on the union; Fail and SensorDropout
    # make some of the lone sensors inexact, others stay exact
    smooth = qf.Sensing(velocity_smoothing=0.2)
    scs = [
        tree(1, 6, 2.0),
        replaced(tree(2, 5, 2.0), faults=[qf.SensorDropout("R2", 0.3, 0.8)]),
        tree(3, 7, 1.5),
        tree(4, 4, 2.0, sensing=smooth),
        replaced(tree(5, 6, 2.0, sensing=smooth), faults=[qf.Fail("R1", 0.5)]),
    ]
    ctrl = CONTROLLERS["closed-form-ff-sum"]
    results = qf.simulate_batch(scs, ctrl())
    for sc, res in zip(scs, results):
        assert_same(res, qf.simulate(sc, ctrl()))
    sizes = [r.meta["timing"]["batch"] for r in results]
    assert sizes == [3, 3, 3, 2, 2]        # two sensing models: two groups


@pytest.mark.filterwarnings("ignore::qpformation.errors.SensingRangeWarning")
def test_imperfect_sensing_of_every_kind_is_joined_and_equals_the_lone_runs() -> None:
    # one joined sensor for runs that differ in noise (flat and growing with distance),
    # range, latency (whole and fractional steps), loss and smoothing, with Fail and
    # SensorDropout faults: the same views as each run's own sensor, bit for bit
    kinds = [
        qf.Sensing(noise_std=0.02, latency=0.1, loss_probability=0.2),
        qf.Sensing(noise_std=0.01, noise_per_metre=0.02, sensing_range=1.4),
        qf.Sensing(latency=0.07, velocity_smoothing=0.3),
        qf.Sensing(noise_std=0.005, sensing_range=1.2, loss_probability=0.1, latency=0.03),
        qf.Sensing(noise_per_metre=0.01),
        qf.Sensing(loss_probability=0.3, velocity_smoothing=0.1),
    ]
    scs = []
    for k, sensing in enumerate(kinds):
        sc = tree(20 + k, 4 + 2 * k, 2.0 + 0.5 * (k % 3), sensing=sensing)
        extra = [qf.Fail("R1", 0.4 + 0.1 * k)] if k % 2 else [qf.SensorDropout("R2", 0.2, 0.9)]
        scs.append(replaced(sc, faults=list(sc.faults) + extra))
    seeds = [11 * k + 5 for k in range(len(scs))]
    sensors = [qb.scenario_sensor(sc, seed) for sc, seed in zip(scs, seeds)]
    joined = qf.sim.sensors.join_sensors(sensors, [0] * len(sensors))
    assert type(joined).__name__ == "_SensorUnion"
    for name in ("closed-form-ff-sum", "qp-sampled-margin"):   # ff: velocities matter
        make = CONTROLLERS[name]
        results = qf.simulate_batch(scs, make(), seeds=seeds)
        assert {r.meta["timing"]["batch"] for r in results} == {len(scs)}
        seen = 0
        for sc, seed, res in zip(scs, seeds, results):
            assert_same(res, qf.simulate(sc, make(), seed=seed))
            seen += sum(int((~res.info[key]).sum()) for key in res.info if key.startswith("seen"))
        assert seen > 0                        # views were held: range, loss and faults acted


def test_grouping_by_control_period_model_and_sensing() -> None:
    base = [tree(k, 5 + k, 1.0) for k in range(6)]
    scs = [base[0], replaced(base[1], dt=0.1), base[2],
           replaced(base[3], robot=qf.SingleIntegrator(0.3)),
           replaced(base[4], sensing=noisy(0)),
           replaced(base[5], dt=0.1)]
    groups = qb._groups(qb._check(scs, qf.ClosedFormSwitching(), None, None))
    assert [[it.index for it in g] for g in groups] == [[0, 2], [1, 5], [3], [4]]
    results = qf.simulate_batch(scs, qf.ClosedFormSwitching())
    assert [r.meta["timing"]["batch"] for r in results] == [2, 2, 2, 1, 1, 2]
    for sc, res in zip(scs, results):
        assert res.dt == sc.dt
        assert_same(res, qf.simulate(sc, qf.ClosedFormSwitching()))


def test_noisy_sensing_of_any_parameters_shares_a_batch() -> None:
    scs = [tree(k, 4 + k, 1.0, sensing=noisy(k)) for k in range(4)]
    assert len(qb._groups(qb._check(scs, qf.ClosedFormSwitching(), None, None))) == 1


def test_iterator_yields_each_index_once_and_memory_budget_chunks() -> None:
    scs = sweep(6, with_noise=False)
    pairs = list(qf.simulate_batch_iter(scs, qf.ClosedFormSwitching(), memory_budget=1))
    assert sorted(j for j, _ in pairs) == list(range(len(scs)))
    assert all(r.meta["timing"]["batch"] == 1 for _, r in pairs)
    big = list(qf.simulate_batch_iter(scs, qf.ClosedFormSwitching()))
    assert all(r.meta["timing"]["batch"] == len(scs) for _, r in big)
    small, whole = dict(pairs), dict(big)
    for j in range(len(scs)):
        assert_same(small[j], whole[j])


def test_chunk_bytes_bounds_ten_thousand_instances_of_thirty_robots() -> None:
    sc = tree(0, 30, 60.0)
    per = qb.chunk_bytes(sc)
    assert per == 1201 * (30 * (3 * 16 + 1 + 8 + 8 + 16 + 16 + 1 + qb.INFO_BYTES) + 29 * 8)
    chunks = qb._chunks([qb._Item(j, sc, 0) for j in range(10_000)], None, qb.MEMORY_BUDGET)
    assert max(len(c) for c in chunks) * per <= qb.MEMORY_BUDGET
    assert sum(len(c) for c in chunks) == 10_000


def test_a_chunk_takes_about_its_estimated_recording_at_its_peak() -> None:
    # the split frees each of the chunk's arrays once split: the peak is about the
    # recording once (chunk_bytes), not the recording and every result beside it
    scs = [tree(k, 30, 10.0) for k in range(20)]
    estimate = sum(qb.chunk_bytes(sc) for sc in scs)
    tracemalloc.start()
    try:
        for _, res in qf.simulate_batch_iter(scs, qf.ClosedFormSwitching(), batch_size=20):
            del res
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= 1.25 * estimate


def test_same_scenario_with_other_seeds() -> None:
    sc = tree(2, 6, 1.5, sensing=noisy(1))
    results = qf.simulate_batch([sc, sc, sc], qf.ClosedFormSwitching(), seeds=[1, 2, 1])
    assert_same(results[0], results[2])
    assert not np.array_equal(results[0].positions, results[1].positions)
    for seed, res in zip([1, 2, 1], results):
        assert_same(res, qf.simulate(sc, qf.ClosedFormSwitching(), seed=seed))


class _FailsLate:
    """Closed-form law that raises once t > 1 s while robot '0/R1' is in its network."""

    name = "fails-late"

    def __init__(self, always: bool = False):
        self.law = qf.ClosedFormSwitching()
        self.always = always

    def reset(self, network, dt):
        self.law.reset(network, dt)

    def compute(self, network, views):
        if self.always or (views.t > 1.0 and "0/R1" in network.robots):
            raise qf.InfeasibleQP("robot '0/R1' past its end", robot="0/R1")
        return self.law.compute(network, views)


def test_an_error_past_a_scenarios_end_does_not_fail_it() -> None:
    scs = [tree(0, 4, 1.0), tree(1, 5, 2.0)]
    results = qf.simulate_batch(scs, _FailsLate())
    for sc, res in zip(scs, results):
        assert_same(res, qf.simulate(sc, _FailsLate()))
    with pytest.raises(qf.InfeasibleQP):
        qf.simulate_batch(scs, _FailsLate(always=True))


# -- the union of networks and of views ----------------------------------------------------
def test_union_of_networks_offsets_rows_and_edges() -> None:
    a, b = tree(0, 4, 1.0), qf.scenarios.paper_fig1()
    u = Network.union([a.network, b.network], ["a", "b"])
    assert u.robots[:4] == tuple(f"a/{r}" for r in a.robots)
    assert u.index("b/R3") == 4 + b.network.index("R3")
    assert u.leads.tolist() == [a.network.lead, 4 + b.network.lead]
    assert u.lead == a.network.lead
    np.testing.assert_array_equal(u.goal, [a.network.goal, b.network.goal])
    np.testing.assert_array_equal(u.leader, np.r_[a.network.leader, b.network.leader + 4])
    np.testing.assert_array_equal(u.target, np.r_[a.network.target, b.network.target + 4])
    assert u.constraints == a.network.constraints + b.network.constraints
    q = np.r_[a.initial_positions(), b.initial_positions()]
    np.testing.assert_array_equal(u.constraint_values(q), np.r_[
        a.network.constraint_values(a.initial_positions()),
        b.network.constraint_values(b.initial_positions())])
    np.testing.assert_array_equal(u.setpoints(q), np.r_[a.network.setpoints(q[:4]),
                                                        b.network.setpoints(q[4:])])


def test_teams_of_a_union_are_its_networks() -> None:
    nets = [tree(0, 4, 1.0).network, qf.scenarios.paper_fig1().network,
            tree(5, 9, 1.0).network]
    assert len(nets[0].teams()) == 1
    np.testing.assert_array_equal(nets[1].teams()[0][0], np.arange(nets[1].n))
    np.testing.assert_array_equal(nets[1].teams()[0][1], np.arange(nets[1].m))
    u = Network.union(nets)
    teams = u.teams()
    assert len(teams) == 3
    r0, e0 = 0, 0
    for net, (rows, edges) in zip(nets, teams):
        np.testing.assert_array_equal(rows, r0 + np.arange(net.n))
        np.testing.assert_array_equal(edges, e0 + np.arange(net.m))
        r0, e0 = r0 + net.n, e0 + net.m


def test_central_qp_solves_each_team_of_a_batch_alone() -> None:
    pytest.importorskip("osqp")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.QPFormationWarning)
        relaxes = qf.scenarios.random_faulted_tree(5, seed=1).replace(duration=27.0)
        solved = qf.scenarios.random_faulted_tree(6, seed=2).replace(duration=27.0)
    scs = [solved, relaxes, tree(3, 15, 20.0)]

    def make() -> qf.CentralisedQP:
        return qf.CentralisedQP(safety="sampled", fault_tolerant=True)

    ctrl = make()
    results = qf.simulate_batch(scs, ctrl)
    assert ctrl.setups == len(scs)                  # one problem per team, set up once
    # the faulted tree's team QP is relaxed at some steps (from 25.25 s) while another
    # team's QP is solved as built at the same steps: each team has its own ladder
    relaxed = (results[1].info["status"] >= QP.RELAXED_POSITIVITY).any(axis=1)
    as_built = (results[0].info["status"] == QP.OPTIMAL).any(axis=1)
    assert (relaxed & as_built).any()
    for sc, res in zip(scs, results):
        assert_same(res, qf.simulate(sc, make()))


def test_union_of_one_network_is_that_network() -> None:
    net = tree(3, 7, 1.0).network
    u = Network.union([net])
    for f in dataclasses.fields(Network):
        x, y = getattr(u, f.name), getattr(net, f.name)
        if f.name == "robots":
            assert x == tuple(f"0/{r}" for r in y)
        elif isinstance(y, np.ndarray):
            assert x.shape == y.shape and np.array_equal(x, y), f.name
        elif f.name not in ("_index", "_other"):
            assert x == y, f.name


def test_every_network_field_declares_or_infers_its_union_rule() -> None:
    for f in dataclasses.fields(Network):
        rule = f.metadata.get("union")
        assert rule is None or rule in qpformation.model.network.UNION_RULES, f.name


@dataclasses.dataclass(frozen=True, eq=False)
class _Stiff(Network):
    stiffness: np.ndarray | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class _Indexed(Network):
    mirror: np.ndarray | None = None


def _extend(cls, net: Network, **extra) -> Network:
    return cls(**{f.name: getattr(net, f.name) for f in dataclasses.fields(Network)}, **extra)


def test_a_new_per_edge_field_is_joined_and_an_undeclared_index_is_refused() -> None:
    a, b = tree(0, 4, 1.0).network, tree(1, 6, 1.0).network
    ca = _extend(_Stiff, a, stiffness=np.full(a.m, 2.0))
    cb = _extend(_Stiff, b, stiffness=np.full(b.m, 3.0))
    u = _Stiff.union([ca, cb])
    np.testing.assert_array_equal(u.stiffness, np.r_[np.full(a.m, 2.0), np.full(b.m, 3.0)])
    ia = _extend(_Indexed, a, mirror=np.arange(a.n))
    ib = _extend(_Indexed, b, mirror=np.arange(b.n))
    with pytest.raises(qf.errors.BatchError, match="'mirror'"):
        _Indexed.union([ia, ib])


def test_union_of_different_speed_limits_keeps_each_robots() -> None:
    a = tree(0, 4, 1.0)
    b = replaced(tree(1, 4, 1.0), robot=qf.SingleIntegrator(0.5))
    u = Network.union([a.network, b.network])
    np.testing.assert_array_equal(u.max_speeds, np.r_[a.network.max_speeds, np.full(4, 0.5)])
    assert u.max_speed == max(a.network.max_speed, 0.5)
    with pytest.raises(qf.errors.BatchError, match="no network"):
        Network.union([])
    with pytest.raises(qf.errors.InvalidTypeError, match="part 1"):
        Network.union([a.network, a])  # type: ignore[list-item]


@dataclasses.dataclass(frozen=True)
class _TargetViews(Views):
    target: np.ndarray | None = None


def test_views_are_joined_field_by_field() -> None:
    v1 = _TargetViews(0.5, np.zeros((2, 2)), np.ones((2, 2)), np.full((1, 2), 2.0),
                      target=np.full((1, 2), 3.0))
    v2 = _TargetViews(0.5, np.ones((3, 2)), np.zeros((3, 2)), np.full((2, 2), 4.0),
                      target=np.full((2, 2), 5.0))
    u = qb.concat_views([v1, v2], [0, 1])
    assert isinstance(u, _TargetViews) and u.t == 0.5
    assert qb.concat_views([v1, dataclasses.replace(v2, t=0.7)], [0, 1], t=0.7).t == 0.7
    with pytest.raises(qf.errors.BatchError, match="Views.t differs"):
        qb.concat_views([v1, dataclasses.replace(v2, t=0.7)], [0, 1])
    assert u.own.shape == (5, 2) and u.leader_velocity is None
    np.testing.assert_array_equal(u.target[:, 0], [3.0, 5.0, 5.0])
    with pytest.raises(qf.errors.BatchError,
                       match=r"scenarios\[7\] gives no Views.leader_velocity"):
        qb.concat_views([v1, dataclasses.replace(v2, leader_velocity=np.zeros((3, 2)))],
                        [7, 8])


# -- bad input -------------------------------------------------------------------------------
def test_bad_input_is_a_named_error() -> None:
    sc = tree(0, 3, 0.5)
    ctrl = qf.ClosedFormSwitching()
    with pytest.raises(qf.InvalidInputError, match="empty"):
        qf.simulate_batch([], ctrl)
    with pytest.raises(qf.errors.InvalidTypeError, match=r"scenarios\[1\] is a str"):
        qf.simulate_batch([sc, "paper"], ctrl)
    with pytest.raises(qf.errors.InvalidTypeError, match="one Scenario"):
        qf.simulate_batch(sc, ctrl)  # type: ignore[arg-type]
    with pytest.raises(qf.InvalidInputError, match="seeds has 1 entries for 2 scenarios"):
        qf.simulate_batch([sc, sc], ctrl, seeds=[1])
    with pytest.raises(qf.errors.InvalidTypeError, match=r"seeds\[1\]"):
        qf.simulate_batch([sc, sc], ctrl, seeds=[1, 2.5])
    with pytest.raises(qf.errors.InvalidTypeError, match=r"seeds\[0\]"):
        qf.simulate_batch([sc], ctrl, seeds=[True])
    for bad in (0, -3):
        with pytest.raises(qf.InvalidInputError, match="batch_size"):
            qf.simulate_batch([sc], ctrl, batch_size=bad)
    with pytest.raises(qf.errors.InvalidTypeError, match="batch_size"):
        qf.simulate_batch([sc], ctrl, batch_size=2.0)  # type: ignore[arg-type]
    with pytest.raises(qf.errors.InvalidTypeError, match="controller"):
        qf.simulate_batch([sc], object())  # type: ignore[arg-type]
    with pytest.raises(qf.InvalidInputError, match="memory_budget"):
        qf.simulate_batch_iter([sc], ctrl, memory_budget=0)
    for exc in (qf.InvalidInputError, qf.errors.InvalidTypeError, qf.errors.BatchError):
        assert issubclass(exc, qf.QPFormationError)


def test_bad_input_fails_before_anything_runs() -> None:
    calls = []

    class Counting(qf.ClosedFormSwitching):
        def compute(self, network, views):
            calls.append(1)
            return super().compute(network, views)

    with pytest.raises(qf.errors.InvalidTypeError):
        qf.simulate_batch_iter([tree(0, 3, 0.5), 1], Counting())  # type: ignore[list-item]
    assert not calls


def test_controller_info_that_cannot_be_split_is_refused() -> None:
    class Odd(qf.ClosedFormSwitching):
        def compute(self, network, views):
            out = super().compute(network, views)
            return dataclasses.replace(out, info={"team": np.zeros(network.n + network.m + 1)})

    with pytest.raises(qf.errors.BatchError, match="'team'"):
        qf.simulate_batch([tree(0, 3, 0.5), tree(1, 4, 0.5)], Odd())


def test_bench_batch_rows_check_the_sweep_bit_for_bit() -> None:
    from qpformation import cli
    from qpformation.bench import laws as bench

    rows = bench.batch_rows(6, duration=1.0) + bench.batch_rows(4, duration=1.0,
                                                                 sensing=bench.NOISY)
    assert [r["controller"] for r in rows] == ["closed-form", "qp-exact"] * 2
    assert [r["sensing"] for r in rows] == ["perfect"] * 2 + ["noisy"] * 2
    assert all(r["equal"] == "bit for bit" for r in rows)
    assert [r["instances"] for r in rows] == [6, 6, 4, 4]
    noisy = bench.batch_sweep(4, duration=1.0, sensing=bench.NOISY)
    assert all(sc.sensing == bench.NOISY for sc in noisy)
    sweep = bench.batch_sweep(6, duration=1.0)
    assert all(4 <= sc.network.n <= 30 and len(sc.faults) == 1 for sc in sweep)
    assert cli.build_parser().parse_args(["bench", "--batch"]).batch
