"""Bounded resources and numerical limits.

Requests over the budget of :mod:`qpformation.limits` are refused up front with a
``ResourceLimitError`` giving the size and the limit; graphs build in linear time;
``saturate`` does not overflow; a critical band thinner than one step's travel
warns; no non-finite number reaches a ``SimResult`` without a named error.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import qpformation as qf
from qpformation.experiment import planning as plan
from qpformation.sim.sensors import make_sensor


def refused(call: Callable[[], Any], *names: str) -> str:
    """Assert ``call`` raises a ResourceLimitError (a ValueError) naming ``names``."""
    with pytest.raises(qf.errors.ResourceLimitError) as info:
        call()
    assert isinstance(info.value, qf.QPFormationError) and isinstance(info.value, ValueError)
    msg = str(info.value)
    for name in names:
        assert name in msg, f"message {msg!r} does not name {name!r}"
    return msg


# ------------------------------------------------------------------ budget


def test_budget_is_stated() -> None:
    assert qf.limits.MEMORY_BUDGET == 4 * 2**30
    assert qf.limits.MAX_STEPS == 10**7
    assert qf.limits.MAX_SUBSTEPS == 10**7


def test_too_many_control_steps() -> None:
    refused(lambda: qf.scenarios.paper_line(dt=1e-7, duration=1e4), "dt", "duration",
            "1e+11 control steps", "1e+07", "MAX_STEPS")


def test_steps_that_overflow_float64() -> None:
    refused(lambda: qf.scenarios.paper_line(duration=1e300, dt=1e-10), "inf control steps",
            "MAX_STEPS")


def test_results_over_the_memory_budget() -> None:
    refused(lambda: qf.scenarios.random_tree(2000, dt=0.01, duration=1000.0), "2000 robots",
            "GiB", "4 GiB", "MEMORY_BUDGET")


def test_budget_can_be_raised_or_lowered(monkeypatch: pytest.MonkeyPatch) -> None:
    qf.scenarios.paper_line(duration=10.0)
    monkeypatch.setattr(qf.limits, "MAX_STEPS", 100)
    refused(lambda: qf.scenarios.paper_line(duration=10.0), "200 control steps", "100 steps")


def test_sensing_latency_buffer_over_the_budget() -> None:
    refused(lambda: qf.scenarios.paper_line(sensing=qf.Sensing(latency=1e9)),
            "Sensing.latency", "1e+09 s", "894.1 GiB", "4 GiB", "MEMORY_BUDGET")


def test_sensing_latency_buffer_checked_when_a_sensor_is_made() -> None:
    net = qf.scenarios.paper_line().network
    refused(lambda: make_sensor(qf.Sensing(latency=1e9), net, 0.05), "Sensing.latency", "894.1 GiB")


def test_long_latency_within_the_budget_runs() -> None:
    s = qf.scenarios.paper_line(duration=1.0, sensing=qf.Sensing(latency=100.0))
    r = qf.simulate(s, qf.ClosedFormSwitching())
    assert np.isfinite(r.positions).all()


@pytest.mark.parametrize("model", [qf.Unicycle(substep=1e-9),
                                   qf.CarLike(substep=1e-9)], ids=["unicycle", "car"])
def test_model_substep_too_small_for_the_run(model: qf.model.RobotModel) -> None:
    refused(lambda: qf.scenarios.paper_line(robot=model), f"{type(model).__name__}.substep",
            "1e-09 s", "sub-steps", "MAX_SUBSTEPS")


def test_model_substep_too_small_for_one_step() -> None:
    refused(lambda: qf.Unicycle(substep=1e-9).step(np.zeros((1, 3)), np.zeros((1, 2)), 0.05,
                                                   np.ones(1)),
            "Unicycle.substep", "5e+07 sub-steps per step", "MAX_SUBSTEPS")


# ------------------------------------------------------------------ graphs in linear time


def test_graphs_of_100000_robots_build() -> None:
    """Built in linear time (measured at ~1 s; no timing asserted here)."""
    n = 100_000
    names = [f"R{k}" for k in range(n)]
    rng = np.random.default_rng(0)
    parents = [int(rng.integers(0, k)) for k in range(1, n)]
    # edges in reverse order: a follower's edge comes before its leader's
    edges = [(names[p], names[k + 1], (0.0, -1.0)) for k, p in enumerate(parents)][::-1]
    f = qf.FormationGraph(lead="R0", goal=(0.0, 6.0), edges=edges)
    c = qf.ConstraintGraph([qf.RangeConstraint(b, a) for a, b, _ in edges])
    assert len(f.robots) == n and f.robots[0] == "R0" and f.robots is f.robots
    assert len(c) == n - 1
    assert f.leader_of(names[-1]) == names[parents[-1]]
    assert f.leader_of("R0") is None
    sp = f.setpoints()
    depth = np.zeros(n, dtype=int)
    for k, p in enumerate(parents):
        depth[k + 1] = depth[p] + 1
    assert np.allclose([sp[r][1] for r in names], 6.0 - depth)


def test_long_chain_given_backwards() -> None:
    n = 5000
    edges = [(f"R{k}", f"R{k + 1}", (1.0, 0.0)) for k in range(n - 1)][::-1]
    f = qf.FormationGraph(lead="R0", goal=(0.0, 0.0), edges=edges)
    assert f.setpoints()[f"R{n - 1}"].tolist() == [n - 1.0, 0.0]


def test_long_cycle_is_still_named() -> None:
    n = 20_000
    edges = [("L", "A", (0.0, 1.0))] + [(f"C{k}", f"C{(k + 1) % n}", (1.0, 0.0))
                                         for k in range(n)]
    with pytest.raises(qf.errors.GraphError, match="cycle") as info:
        qf.FormationGraph(lead="L", goal=(0.0, 0.0), edges=edges)
    assert "C0 -> C1" in str(info.value)
# ------------------------------------------------------------------ saturate


@pytest.mark.parametrize("scale", [1.0, 1e150, 1e155, 1e200, 1e300, 1.7e308])
def test_saturate_keeps_direction_without_overflow(scale: float) -> None:
    u = np.array([[0.6, 0.8], [-1.0, 0.0], [0.6, -0.8]]) * scale
    w, limited = qf.model.robots.saturate(u, 0.2)
    assert np.isfinite(w).all()
    assert np.allclose(np.linalg.norm(w, axis=1), 0.2)
    assert np.allclose(w / 0.2, [[0.6, 0.8], [-1.0, 0.0], [0.6, -0.8]])
    assert limited.all()


def test_saturate_below_the_limit_is_exact() -> None:
    u = np.array([[0.1, 0.05], [0.0, 0.0], [1e-300, -1e-300]])
    w, limited = qf.model.robots.saturate(u, 0.2)
    assert np.array_equal(w, u) and not limited.any()


def test_saturate_infinite_command_keeps_its_direction() -> None:
    u = np.array([[np.inf, 5.0], [-np.inf, np.inf], [0.0, -np.inf]])
    w, limited = qf.model.robots.saturate(u, 0.2)
    s = 0.2 / math.sqrt(2)
    assert np.allclose(w, [[0.2, 0.0], [-s, s], [0.0, -0.2]]) and limited.all()


def test_huge_gain_moves_at_full_speed() -> None:
    s = qf.scenarios.paper_line(duration=2.0, stop_robot=None)
    r = qf.simulate(s, qf.ClosedFormSwitching(gain=1e200))
    assert np.isfinite(r.positions).all()
    lead = r.robots.index("R1")
    assert r.positions[-1, lead, 1] == pytest.approx(0.4, abs=1e-9)  # 0.2 m/s for 2 s


def test_gain_that_overflows_is_a_named_error() -> None:
    s = qf.scenarios.paper_line(duration=2.0, stop_robot=None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)         # numpy's overflow warning
        with pytest.raises(qf.errors.NonFiniteError) as info:
            qf.simulate(s, qf.ClosedFormSwitching(gain=1.7e308))
    err = info.value
    assert isinstance(err, ValueError)
    assert (err.robot, err.t, err.quantity) == ("R1", 0.0, "command")
    assert "'R1'" in str(err) and "t = 0 s" in str(err) and "inf" in str(err)


# ------------------------------------------------------------------ thin critical band


def test_critical_band_thinner_than_one_step_warns() -> None:
    with pytest.warns(qf.errors.CriticalBandWarning, match=r"R2->R1.*1e-09 m") as rec:
        qf.scenarios.paper_line(radius=1.6, critical_radius=1.6 - 1e-9)
    msg = str(rec[0].message)
    assert "0.02 m" in msg and "dt" in msg


def test_large_dt_warns() -> None:
    with pytest.warns(qf.errors.CriticalBandWarning, match="R2->R1"):
        qf.scenarios.paper_line(dt=2.0)


def test_user_constraint_band_thinner_than_one_step_warns() -> None:
    c = qf.ConvexConstraint("R2", "R1", g=lambda a, b: float(np.dot(b - a, b - a) - 2.56),
                            grad_source=lambda a, b: -2 * (b - a),
                            grad_target=lambda a, b: 2 * (b - a), threshold=-1e-6)
    with pytest.warns(qf.errors.CriticalBandWarning, match="R2->R1"):
        qf.scenarios.paper_line().replace(constraints=[c, qf.RangeConstraint("R3", "R2")])


def test_paper_scenarios_do_not_warn() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        qf.scenarios.paper_line()
        qf.scenarios.paper_fig1()
        qf.scenarios.random_tree(20)


# ------------------------------------------------------------------ no NaN reaches a result


class BreaksAt(qf.ClosedFormSwitching):
    """The closed-form law, but robot ``row``'s command is NaN from ``after`` [s] on."""

    def __init__(self, row: int, after: float) -> None:
        super().__init__()
        object.__setattr__(self, "_row", row)
        object.__setattr__(self, "_after", after)

    def compute(self, network: qf.model.Network, views: qf.controllers.Views,
                nominal: Any = None) -> qf.controllers.ControlOutput:
        out = super().compute(network, views)
        if views.t >= self._after - 1e-9:
            out.u[self._row] = np.nan
        return out


@pytest.mark.parametrize("sensing", [None, qf.Sensing(noise_std=0.01)],
                         ids=["perfect", "noisy"])
def test_nan_command_mid_run_names_robot_and_time(sensing: Any) -> None:
    s = qf.scenarios.paper_line(duration=2.0, sensing=sensing)
    with pytest.raises(qf.errors.NonFiniteError) as info:
        qf.simulate(s, BreaksAt(1, 0.5))
    err = info.value
    assert (err.robot, err.quantity) == ("R2", "command")      # at the sample it appears
    assert err.t == pytest.approx(0.5)
    assert "'R2'" in str(err) and "t = 0.5 s" in str(err)


def test_nan_command_at_the_last_sample_names_robot_and_time() -> None:
    s = qf.scenarios.paper_line(duration=2.0)
    with pytest.raises(qf.errors.NonFiniteError) as info:
        qf.simulate(s, BreaksAt(2, 2.0))
    assert (info.value.robot, info.value.t, info.value.quantity) == ("R3", 2.0, "command")


def test_result_with_nan_cannot_be_made() -> None:
    r = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    fields = {k: getattr(r, k) for k in r.__dataclass_fields__}
    fields["velocities"] = r.velocities.copy()
    fields["velocities"][7, 2, 0] = np.inf
    with pytest.raises(qf.errors.NonFiniteError, match=r"velocity of robot 'R3' at t = 0.35 s"):
        qf.SimResult(**fields)


def test_result_with_nan_constraint_value_names_the_edge() -> None:
    r = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    fields = {k: getattr(r, k) for k in r.__dataclass_fields__}
    fields["constraint_values"] = r.constraint_values.copy()
    fields["constraint_values"][3, 1] = np.nan
    with pytest.raises(qf.errors.NonFiniteError, match=r"constraint 'R3->R2' at t = 0.15 s"):
        qf.SimResult(**fields)


def test_check_step_for_a_simulator() -> None:
    net = qf.scenarios.paper_line().network
    u = np.zeros((3, 2))
    qf.model.guards.check_step(net, 1.0, u, np.zeros((3, 2)))
    u[2, 1] = -np.inf
    with pytest.raises(qf.errors.NonFiniteError, match=r"command of robot 'R3' at t = 1 s"):
        qf.model.guards.check_step(net, 1.0, u, np.zeros((3, 2)))
    q = np.zeros((3, 2))
    q[0, 0] = np.nan
    with pytest.raises(qf.errors.NonFiniteError, match=r"position of robot 'R1' at t = 1 s"):
        qf.model.guards.check_step(net, 1.0, u, q)


def test_sensors_copy_and_pickle() -> None:
    import copy
    import pickle

    net = qf.scenarios.paper_line().network
    sensor = make_sensor(qf.Sensing(noise_std=0.1), net, 0.05, seed=3)
    q = qf.scenarios.paper_line().initial_positions()
    twin = copy.deepcopy(sensor)
    back = pickle.loads(pickle.dumps(sensor))
    seen = sensor.observe(0.0, q).source
    for s in (twin, back):
        assert s.exact is False
        np.testing.assert_array_equal(s.observe(0.0, q).source, seen)


# ------------------------------------------------------------------ sweeps

SWEEP = """
[experiment]
name = "big"
[scenario]
builtin = "random_tree"
duration = 1.0
dt = 0.1
goal_distance = 1.0
[sweep]
instances = {instances}
robots = [4, 8]
[[controllers]]
name = "closed-form"
"""


def _sweep(instances: str) -> Any:
    from qpformation.experiment import parse_experiment

    return parse_experiment(SWEEP.format(instances=instances), source="big.toml")


def test_instance_limit_is_stated() -> None:
    assert qf.limits.MAX_INSTANCES == 10**6


@pytest.mark.parametrize("instances,shown", [("1000000000", "1,000,000,000"),
                                             ("1e9", "1,000,000,000"),
                                             ("1000001", "1,000,001")])
def test_too_many_sweep_instances(instances: str, shown: str) -> None:
    refused(lambda: _sweep(instances), "big.toml", "sweep.instances", shown,
            "limit of 1,000,000", "MAX_INSTANCES")


def test_instance_limit_can_be_raised_or_lowered(monkeypatch: pytest.MonkeyPatch) -> None:
    assert _sweep("1000000").instances == 10**6
    monkeypatch.setattr(qf.limits, "MAX_INSTANCES", 10)
    refused(lambda: _sweep("11"), "11 scenario instances", "limit of 10")
    monkeypatch.setattr(qf.limits, "MAX_INSTANCES", 2 * 10**6)
    assert _sweep("2000000").instances == 2 * 10**6


def test_preflight_of_a_million_instances_builds_a_sample(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from qpformation.experiment import Experiment
    from qpformation.experiment import comparison as runner

    ex = _sweep("1000000")
    built: list[int] = []
    real = Experiment._build

    def counting(self: Experiment, instance: int) -> Any:
        built.append(instance)
        return real(self, instance)

    monkeypatch.setattr(Experiment, "_build", counting)
    runner.preflight(ex)
    assert built == plan.preflight_instances(ex)
    assert len(built) == plan.PREFLIGHT_SAMPLE
    assert built[:32] == list(range(32)) and max(built) > 1000
    assert plan.preflight_instances(ex) == built          # the same sample every time


def test_first_run_of_a_million_instances_without_building_them(
        tmp_path: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    from qpformation.experiment import Experiment
    from qpformation.experiment import comparison as runner

    ex = _sweep("1000000")
    built: list[int] = []
    real_build, real_write = Experiment._build, runner.write_run

    def counting(self: Experiment, instance: int) -> Any:
        built.append(instance)
        return real_build(self, instance)

    def stop_after_one(*args: Any, **kwargs: Any) -> None:
        if (tmp_path / "out" / "runs" / "00000-00-closed-form.json").exists():
            raise KeyboardInterrupt
        real_write(*args, **kwargs)

    monkeypatch.setattr(Experiment, "_build", counting)
    monkeypatch.setattr(runner, "write_run", stop_after_one)
    with pytest.raises(runner.Interrupted) as info:
        runner.compare(ex, tmp_path / "out", jobs=1, batch_size=1, progress=False)
    assert (info.value.saved, info.value.total) == (1, 10**6)
    assert len(built) == plan.PREFLIGHT_SAMPLE + 2         # the sample, then two runs
    assert [p.name for p in (tmp_path / "out" / "runs").iterdir()] == ["00000-00-closed-form.json"]
