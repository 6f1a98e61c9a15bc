"""Bounded resources and numerical limits.

Requests over the budget of :mod:`qpformation.limits` are refused up front with a
``ResourceLimitError`` giving the size and the limit; graphs build in linear time;
``saturate`` does not overflow; a critical band thinner than one step's travel
warns; no non-finite number reaches a ``SimResult`` without a named error.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import qpformation as qf


def refused(call: Callable[[], Any], *names: str) -> str:
    """Assert ``call`` raises a ResourceLimitError (a ValueError) naming ``names``."""
    with pytest.raises(qf.ResourceLimitError) as info:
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
    refused(lambda: qf.Sensing(latency=1e9).make(net, 0.05), "Sensing.latency", "894.1 GiB")


def test_long_latency_within_the_budget_runs() -> None:
    s = qf.scenarios.paper_line(duration=1.0, sensing=qf.Sensing(latency=100.0))
    r = qf.simulate(s, qf.ClosedFormSwitching())
    assert np.isfinite(r.positions).all()


@pytest.mark.parametrize("model", [qf.Unicycle(substep=1e-9),
                                   qf.CarLike(substep=1e-9)], ids=["unicycle", "car"])
def test_model_substep_too_small_for_the_run(model: qf.RobotModel) -> None:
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
    with pytest.raises(qf.GraphError, match="cycle") as info:
        qf.FormationGraph(lead="L", goal=(0.0, 0.0), edges=edges)
    assert "C0 -> C1" in str(info.value)
