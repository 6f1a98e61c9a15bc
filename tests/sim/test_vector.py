"""VectorStepper: runs stepped together on their own clocks, each equal to its lone run."""

from __future__ import annotations

import numpy as np
import pytest
from support.runs import noisy, tree

import qpformation as qf
from qpformation.sim.vector import VectorStepper


def _runs():
    return [tree(1, 5, 2.0), tree(2, 5, 1.5), tree(3, 7, 2.5)]


def _lone(scenarios, controller, seeds):
    return [qf.simulate(sc, controller(), seed=s) for sc, s in zip(scenarios, seeds)]


@pytest.mark.parametrize("controller", [qf.ClosedFormSwitching,
                                        lambda: qf.QPSafetyFilter(safety="sampled")])
@pytest.mark.parametrize("sensing", [None, "noisy"])
def test_each_run_is_its_lone_run_through_resets_on_its_own_clock(controller, sensing):
    scs = _runs()
    if sensing:
        scs = [sc.replace(sensing=noisy(k)) for k, sc in enumerate(scs)]
    seeds = [4, 5, 6]
    lone = _lone(scs, controller, seeds)
    st = VectorStepper(scs, controller(), seeds=seeds)
    assert st.runs == 3 and st.network.n == sum(sc.network.n for sc in scs)
    # run 1 is started again after 9 steps, run 2 after 17: their clocks then differ
    restart = {9: 1, 17: 2}
    seen = [0, 0, 0]
    for step in range(40):
        if step in restart:
            j = restart[step]
            st.reset(np.arange(3) == j, seeds=[seeds[j]])
        views = st.observe()
        q = st.positions
        for j in range(3):
            k = int(st.k[j])
            if k <= scs[j].steps:
                rows = slice(st.row0[j], st.row0[j + 1])
                np.testing.assert_array_equal(q[rows], lone[j].positions[k])
                np.testing.assert_array_equal(views.own[rows], lone[j].positions[k])
                seen[j] += 1
        if (st.k >= st.steps).all():
            break
        out = st.act(views)
        for j in range(3):
            k = int(st.k[j]) - 1
            if k < scs[j].steps:
                rows = slice(st.row0[j], st.row0[j + 1])
                np.testing.assert_array_equal(out.u[rows], lone[j].commands[k])
    assert min(seen) > 20


def test_faults_act_on_each_runs_own_clock():
    sc = qf.scenarios.paper_line(stop_start=0.5, stop_duration=0.5, duration=2.0)
    st = VectorStepper([sc, sc])                      # commands applied as given
    st.reset()
    u = np.tile([[0.0, 0.1]], (6, 1))
    st.observe()
    for _ in range(5):                                # run 1 restarts 5 steps later
        st.act(st.observe(), u)
    st.reset(np.array([False, True]))
    moved = []
    for _ in range(20):
        before = st.positions
        st.act(st.observe(), u)
        moved.append(st.positions[[2, 5], 1] - before[[2, 5], 1])
    moved = np.array(moved)                           # R3's motion per step, in each run
    stopped = moved == 0.0
    assert stopped[:, 0].sum() == 10 and stopped[:, 1].sum() == 10
    assert np.flatnonzero(stopped[:, 0])[0] == 5 and np.flatnonzero(stopped[:, 1])[0] == 10


def test_bad_input_is_named():
    sc = qf.scenarios.paper_line(duration=1.0)
    with pytest.raises(qf.InvalidInputError, match="at least one"):
        VectorStepper([])
    with pytest.raises(qf.errors.InvalidTypeError, match=r"scenarios\[1\]"):
        VectorStepper([sc, "paper"])
    with pytest.raises(qf.errors.BatchError, match="control period"):
        VectorStepper([sc, sc.replace(dt=0.1)])
    with pytest.raises(qf.errors.BatchError, match="robot model"):
        VectorStepper([sc, sc.replace(robot=qf.SingleIntegrator(0.3))])
    with pytest.raises(qf.InvalidInputError, match="2 seeds for 1"):
        VectorStepper([sc], seeds=[1, 2])
    with pytest.raises(qf.InvalidInputError, match="seed"):
        VectorStepper([sc], seeds=[-1])
    st = VectorStepper([sc, sc])
    with pytest.raises(qf.InvalidInputError, match="1 seeds for 2 runs"):
        st.reset(seeds=[3])
    bad = np.zeros((6, 2))
    bad[4, 1] = np.nan
    with pytest.raises(qf.errors.NonFiniteError, match="'1/R2'"):
        st.act(st.observe(), bad)
