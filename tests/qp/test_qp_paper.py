"""The paper's §VI experiment (three robots in a line, R3 stopped 15–22 s) under the QP filter.

Each backend runs the experiment once (module-scoped fixture); the closed-form law's run
is the comparison for the mode switches.
"""

from __future__ import annotations

import numpy as np
import pytest
from support.qp_problems import BACKENDS, installed

import qpformation as qf


@pytest.fixture(scope="module")
def scenario():
    return qf.scenarios.paper_line()


@pytest.fixture(scope="module", params=BACKENDS)
def run(request, scenario):
    if not installed(request.param):
        pytest.skip(f"QP backend {request.param!r} is not installed")
    return qf.simulate(scenario, qf.QPSafetyFilter(gain=1.0, backend=request.param))


def _at(res, t):
    return int(np.argmin(np.abs(res.t - t)))


def test_no_robot_ever_unsafe(run):
    assert (run.modes != qf.Mode.UNSAFE).all()
    assert (run.modes == qf.Mode.CRITICAL).any()       # the filter did have work to do


def test_no_constraint_edge_grows_past_critical_radius_plus_one_step(run, scenario):
    bound = 1.3 + scenario.robot.max_speed * scenario.dt
    assert run.edge_distances().max() <= bound


def test_r1_and_r2_wait_during_the_last_second_of_the_stop(run):
    i, j = _at(run, 21.0), _at(run, 22.0)
    moved = np.linalg.norm(run.positions[j] - run.positions[i], axis=1)
    rows = [run.robots.index(r) for r in ("R1", "R2")]
    assert (moved[rows] < 0.01).all(), moved


def test_lead_and_formation_reach_their_targets_by_45_s(run):
    k = _at(run, 45.0)
    err = np.linalg.norm(run.positions[k] - run.setpoints()[k], axis=1)
    assert (err < 0.01).all(), err


def test_every_qp_was_solved_as_built(run):
    status = run.info["status"]
    assert not run.info["relaxed"].any() and not run.info["stopped"].any()
    assert set(np.unique(status)) <= {0, 1}


def test_same_trajectory_as_exact(run, scenario):
    ref = qf.simulate(scenario, qf.QPSafetyFilter(gain=1.0, backend="exact"))
    np.testing.assert_allclose(run.positions, ref.positions, rtol=0, atol=1e-6)
