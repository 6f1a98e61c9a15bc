"""compare under faults of its own: a worker that dies, two compares on one folder."""

from __future__ import annotations

import multiprocessing
import os
import signal
import subprocess
import sys

import pytest

import qpformation as qf
from qpformation.cli import main
from qpformation.controllers import ClosedFormSwitching, register_controller
from qpformation.experiment import parse_experiment
from qpformation.experiment import run as runner

SWEEP = """
[experiment]
name = "faults"
seed = 5

[scenario]
builtin = "random_tree"
goal_distance = 2.0
duration = 3.0
dt = 0.05

[sweep]
instances = 8
robots = [4, 12]

[[controllers]]
name = "closed-form"

[[controllers]]
name = "test-dies-on-big-teams"
"""


class _DiesOnBigTeams(ClosedFormSwitching):
    """Kills its own worker process on a team with a robot R10 (11 robots or more)."""

    def reset(self, network, dt):
        if multiprocessing.parent_process() is not None and any(
                r.rsplit("/", 1)[-1] == "R10" for r in network.robots):
            os.kill(os.getpid(), signal.SIGKILL)


register_controller("test-dies-on-big-teams", lambda arg, params: _DiesOnBigTeams(**params))


def test_a_dying_worker_costs_only_its_own_runs(tmp_path):
    exp = parse_experiment(SWEEP, source="faults.toml")
    res = runner.compare(exp, tmp_path / "out", jobs=2, batch_size=3, progress=False,
                         figures=False, report=False)
    rows = res.runs[res.runs["controller"] == "test-dies-on-big-teams"]
    big = rows["robots"] >= 11
    assert big.any() and (~big).any()
    assert (rows.loc[big, "status"] == "error").all()
    assert rows.loc[big, "error"].str.contains("worker process died").all()
    assert (rows.loc[~big, "status"] == "ok").all()
    assert (res.runs[res.runs["controller"] == "closed-form"]["status"] == "ok").all()
    assert len(list((tmp_path / "out" / "runs").glob("*.json"))) == 16
    assert not (tmp_path / "out" / runner.LOCK).exists()


def _snapshot(folder):
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def test_a_folder_another_compare_is_writing_is_refused(tmp_path, capsys):
    exp = parse_experiment(SWEEP.replace('[[controllers]]\nname = "test-dies-on-big-teams"\n',
                                         ""), source="faults.toml")
    out = tmp_path / "out"
    runner.compare(exp, out, jobs=1, progress=False, figures=False, report=False)
    holder = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / runner.LOCK).write_text(str(holder.pid))
        before = _snapshot(out)
        with pytest.raises(qf.OutputFolderError, match=f"process {holder.pid}"):
            runner.compare(exp, out, jobs=1, force=True, progress=False)
        assert _snapshot(out) == before                          # nothing touched
        p = tmp_path / "faults.toml"
        p.write_text(exp.text)
        code = main(["compare", str(p), "--out", str(out), "--force"])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1 and "another compare" in err[0]
        assert _snapshot(out) == before
    finally:
        holder.kill()
        holder.wait()
    # the holder is gone: its lock is stale, taken over and removed
    res = runner.compare(exp, out, jobs=1, force=True, progress=False, figures=False,
                         report=False)
    assert res.ran == 8 and not (out / runner.LOCK).exists()
