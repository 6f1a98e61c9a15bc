"""compare with batched simulation: the same rows as one run at a time, chunk by chunk."""

from __future__ import annotations

import pandas as pd
import pytest
from support import non_timing

import qpformation as qf
from qpformation.cli import main
from qpformation.controllers import ClosedFormSwitching, register_controller
from qpformation.experiment import comparison as runner
from qpformation.experiment import parse_experiment
from qpformation.experiment import planning as plan

SWEEP = """
[experiment]
name = "mini"
seed = 11

[scenario]
builtin = "random_faulted_tree"
fault_count = [1, 2]
sensing_share = 0.3
goal_distance = 3.0
duration = 8.0
dt = 0.05

[sweep]
instances = 7
robots = [3, 9]

[[controllers]]
name = "closed-form"

[[controllers]]
name = "qp-exact"

[[controllers]]
name = "qp-exact"
label = "qp-exact:sampled"
safety = "sampled"

[[controllers]]
name = "qp-osqp"
"""

@pytest.fixture(scope="module")
def experiment():
    return parse_experiment(SWEEP, source="mini.toml")


def test_batched_rows_equal_one_run_at_a_time(tmp_path, experiment):
    a = runner.compare(experiment, tmp_path / "batched", jobs=1, batch_size=3,
                       progress=False, figures=False, report=False)
    b = runner.compare(experiment, tmp_path / "alone", jobs=1, batch_size=1,
                       progress=False, figures=False, report=False)
    assert a.ran == b.ran == 28
    assert (a.runs["status"] == "ok").all()
    pd.testing.assert_frame_equal(non_timing(runner.read_runs(tmp_path / "batched")),
                                  non_timing(runner.read_runs(tmp_path / "alone")))
    # and with processes, chunks of the size compare picks
    c = runner.compare(experiment, tmp_path / "procs", jobs=2, progress=False,
                       figures=False, report=False)
    assert c.ran == 28
    pd.testing.assert_frame_equal(non_timing(runner.read_runs(tmp_path / "procs")),
                                  non_timing(runner.read_runs(tmp_path / "alone")))


def test_chunks_group_one_controllers_instances(experiment):
    todo = runner.plan(experiment)
    units = runner.chunks(todo, 3, jobs=1)
    assert sorted(r.run_id for u in units for r in u) == sorted(r.run_id for r in todo)
    for u in units:
        assert len({r.controller for r in u}) == 1 and 1 <= len(u) <= 3
    assert all(len(u) == 1 for u in runner.chunks(todo, 1, jobs=1))
    auto = runner.chunks(todo, None, jobs=2)
    assert max(len(u) for u in auto) <= plan.DEFAULT_BATCH and len(auto) >= 4


def test_resume_reruns_only_the_missing_runs_of_a_chunk(tmp_path, experiment):
    out = tmp_path / "sweep"
    runner.compare(experiment, out, jobs=1, batch_size=4, progress=False, figures=False,
                   report=False)
    before = non_timing(runner.read_runs(out))
    gone = sorted((out / "runs").glob("*.json"))[::5]
    for p in gone:
        p.unlink()
    res = runner.compare(experiment, out, jobs=1, batch_size=4, resume=True, progress=False,
                         figures=False, report=False)
    assert res.ran == len(gone) and res.skipped == 28 - len(gone)
    pd.testing.assert_frame_equal(non_timing(runner.read_runs(out)), before)


class _LargeTeamsFail(ClosedFormSwitching):
    """Refuses teams of more than 8 robots: in a batch, the whole union."""

    def reset(self, network, dt):
        if network.n > 8:
            raise qf.errors.SolverError(f"a team of {network.n} robots")


register_controller("test-large-teams-fail", lambda arg, params: _LargeTeamsFail(**params))


def test_a_failing_run_fails_alone_in_its_chunk(tmp_path):
    text = SWEEP.replace('[[controllers]]\nname = "qp-osqp"\n', "") + """
[[controllers]]
name = "test-large-teams-fail"
"""
    exp = parse_experiment(text.replace("instances = 7", "instances = 10")
                           .replace("robots = [3, 9]", "robots = [4, 12]"), source="f.toml")
    res = runner.compare(exp, tmp_path / "f", jobs=1, batch_size=4, progress=False,
                         figures=False, report=False)
    rows = res.runs[res.runs["controller"] == "test-large-teams-fail"]
    big = rows["robots"] > 8
    assert big.any() and (~big).any()
    assert (rows.loc[big, "status"] == "error").all()
    assert rows.loc[big, "error"].str.contains("SolverError: a team of").all()
    assert (rows.loc[~big, "status"] == "ok").all()
    assert (res.runs[res.runs["controller"] != "test-large-teams-fail"]["status"] == "ok").all()


def test_bad_batch_sizes(tmp_path, experiment, capsys):
    for bad in (0, -3, 2.5, True):
        with pytest.raises(qf.InvalidInputError, match="batch_size"):
            runner.compare(experiment, tmp_path / "x", batch_size=bad, progress=False)
    assert not (tmp_path / "x").exists()
    p = tmp_path / "mini.toml"
    p.write_text(SWEEP)
    code = main(["compare", str(p), "--out", str(tmp_path / "y"), "--batch-size", "0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "batch_size" in err[0]
    assert not (tmp_path / "y").exists()
