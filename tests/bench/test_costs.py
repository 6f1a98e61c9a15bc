"""The phase-by-phase cost table's shape and sums (no timing is asserted)."""

from __future__ import annotations

import math

import pytest

import qpformation as qf
from qpformation.bench.costs import PHASES, cost_rows

EXPERIMENT = """
[experiment]
name = "costs"
seed = 3

[scenario]
builtin = "random_faulted_tree"
fault_count = [1, 2]
sensing_share = 0.5
noise_std = 0.01
latency = 0.1
loss_probability = 0.1
duration = 1.0
dt = 0.05

[sweep]
instances = 6
robots = [4, 8]

[[controllers]]
name = "closed-form"

[[controllers]]
name = "qp-exact"
label = "qp-exact:sampled"
safety = "sampled"
"""


def test_meta_timing_splits_the_loop_into_its_phases() -> None:
    sc = qf.scenarios.random_tree(6, seed=1, duration=1.0,
                                  sensing=qf.Sensing(noise_std=0.01, latency=0.1))
    for res in (qf.simulate(sc, qf.ClosedFormSwitching()),
                *qf.simulate_batch([sc, sc], qf.ClosedFormSwitching(), seeds=[1, 2])):
        timing = res.meta["timing"]
        assert all(timing[k] >= 0.0 for k in PHASES)
        assert sum(timing[k] for k in PHASES) <= timing["loop"]
        # a batch's shares are the chunk's times over its runs, as control_time
        assert timing["control"] == pytest.approx(res.control_time.sum(), rel=1e-9)


def test_cost_rows_add_up(tmp_path) -> None:
    path = tmp_path / "costs.toml"
    path.write_text(EXPERIMENT)
    rows = cost_rows(4, str(path))
    assert [r["controller"] for r in rows] == ["closed-form", "qp-exact:sampled"]
    exp = qf.experiment.load_experiment(path)
    steps = sum(exp.scenario(k).network.n * (exp.scenario(k).steps + 1) for k in range(4))
    for r in rows:
        assert r["robot-steps"] == steps
        parts = [r[f"{c} [µs]"] for c in PHASES.values()] + [
            r[f"{c} [µs]"] for c in ("recording", "setup+split", "metrics", "files")]
        assert all(p >= 0.0 for p in parts)
        assert math.isclose(sum(parts), r["all-in [µs]"], rel_tol=1e-9)
        assert r["all-in / law"] > 0.0
