"""compare under faults of its own; each ends with nothing saved lost.

- the ``compare`` process killed (SIGKILL) at seeded random points of its life:
  every file it left is whole, and ``--resume`` ends with ``runs.csv`` equal to a
  clean run's on every column but the wall-clock ones (:func:`conftest.non_timing`);
- a worker process that dies: only its own runs fail, and the command says so in one line;
- two compares started at once on one folder: one runs it, the other is refused in
  one line naming the first;
- a folder another compare holds: refused, nothing touched; a stale lock is taken;
- a run file damaged on disk before ``--resume``: that run is redone, the rest kept;
- the Dask scheduler killed mid-run: one line naming it and the command that
  finishes the comparison, the saved runs kept, and that command (without the
  scheduler) equal to a clean run; an address where nothing, or no scheduler,
  answers fails within 10 s in one line.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import shlex
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from support import non_timing

import qpformation as qf
from qpformation.cli import main
from qpformation.controllers import ClosedFormSwitching, register_controller
from qpformation.experiment import comparison as runner
from qpformation.experiment import lock, parse_experiment, single

try:
    from distributed import WorkerPlugin
except ImportError:  # the cluster extra is missing: the Dask tests fail on their import
    WorkerPlugin = object

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}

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

#: 60 runs, written three at a time: what the killed compares run.
KILLED = """
[experiment]
name = "killed"
seed = 7

[scenario]
builtin = "random_tree"
goal_distance = 2.0
duration = 6.0
dt = 0.05

[sweep]
instances = 30
robots = [4, 10]
perturb = 0.02

[sweep.faults]
count = 1
start = [0.5, 3.0]
duration = [0.5, 2.0]

[[controllers]]
name = "closed-form"

[[controllers]]
name = "qp-exact"
"""
KILLED_RUNS = 60


class _DiesOnBigTeams(ClosedFormSwitching):
    """Kills its own worker process on a team with a robot R10 (11 robots or more)."""

    def reset(self, network, dt):
        if multiprocessing.parent_process() is not None and any(
                r.rsplit("/", 1)[-1] == "R10" for r in network.robots):
            os.kill(os.getpid(), signal.SIGKILL)


register_controller("test-dies-on-big-teams", lambda arg, params: _DiesOnBigTeams(**params))


def _cli(*args: Any) -> subprocess.Popen[bytes]:
    """``qpformation compare ARGS`` in a process of its own (stderr piped)."""
    return subprocess.Popen([sys.executable, "-m", "qpformation", "compare",
                             *(str(a) for a in args), "--no-progress"], env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _run_files(out: Path) -> list[Path]:
    return sorted((out / "runs").glob("*.json")) if (out / "runs").is_dir() else []


def _wait_for_runs(proc: subprocess.Popen[bytes], out: Path, count: int,
                   timeout: float = 120.0) -> None:
    """Until ``out`` holds ``count`` run files or ``proc`` has ended."""
    deadline = time.monotonic() + timeout
    while len(_run_files(out)) < count and proc.poll() is None:
        if time.monotonic() > deadline:
            pytest.fail(f"fewer than {count} runs in {timeout} s")
        time.sleep(0.005)


def _stamps(out: Path) -> dict[str, tuple[int, int]]:
    """Inode and modification time of every run file: a file run again changes both."""
    return {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in _run_files(out)}


def _all_whole(experiment: Any, out: Path) -> None:
    """Every file a killed compare left is whole: run files, and tables if any."""
    fp = experiment.fingerprint()
    for p in _run_files(out):
        assert runner.read_run(p, fp) is not None, f"{p.name} is not a whole run"
    if (out / "runs.csv").exists():
        runner.read_runs(out)
    if (out / "experiment.json").exists():
        json.loads((out / "experiment.json").read_text())


@pytest.fixture(scope="module")
def killed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any, pd.DataFrame]:
    """The experiment the kills interrupt, and its clean run's rows."""
    folder = tmp_path_factory.mktemp("killed")
    exp = folder / "killed.toml"
    exp.write_text(KILLED)
    experiment = parse_experiment(KILLED, source=str(exp))
    clean = runner.compare(experiment, folder / "clean", jobs=1, progress=False,
                           figures=False, report=False)
    assert clean.ran == KILLED_RUNS and (clean.runs["status"] == "ok").all()
    return exp, experiment, non_timing(runner.read_runs(folder / "clean"))


def test_only_wall_clock_columns_differ_between_two_executions(
        tmp_path: Path, killed: tuple[Path, Any, pd.DataFrame]) -> None:
    """The columns non_timing drops are the only ones two clean runs differ in."""
    _, experiment, clean = killed
    again = runner.compare(experiment, tmp_path / "again", jobs=2, progress=False,
                           figures=False, report=False)
    full = runner.read_runs(again.out)
    pd.testing.assert_frame_equal(non_timing(full), clean)
    assert set(full.columns) - set(clean.columns) == set(qf.experiment.TIMING_COLUMNS)


# --------------------------------------------------------------------------- SIGKILL

_RNG = np.random.default_rng(20031027)
#: Where each kill lands: after this many run files, plus a delay [s]; the last one
#: waits for every run, so it lands while the tables, figures and report are written.
KILLS = [(int(k), float(d)) for k, d in zip(sorted(_RNG.integers(0, KILLED_RUNS, 2)),
                                            _RNG.uniform(0.0, 0.05, 2))]
KILLS.append((KILLED_RUNS, float(_RNG.uniform(0.0, 1.5))))


@pytest.mark.parametrize("after,delay", KILLS, ids=[f"after-{k}-runs+{d:.2f}s"
                                                    for k, d in KILLS])
def test_sigkill_then_resume_equals_a_clean_run(
        tmp_path: Path, killed: tuple[Path, Any, pd.DataFrame], after: int,
        delay: float) -> None:
    exp, experiment, clean = killed
    out = tmp_path / "out"
    proc = _cli(exp, "--out", out, "--jobs", 1, "--batch-size", 3)
    try:
        _wait_for_runs(proc, out, after)
        time.sleep(delay)
        alive = proc.poll() is None
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait()
        err = proc.stderr.read().decode() if proc.stderr else ""
        if proc.stderr:
            proc.stderr.close()
    assert alive, f"the compare ended before it was killed: {err}"
    assert proc.returncode == -signal.SIGKILL
    _all_whole(experiment, out)
    saved = _stamps(out)                  # (a kill after the last run: all of them)
    res = runner.compare(exp, out, jobs=1, resume=True, progress=False, figures=False,
                         report=False)
    assert (res.ran, res.skipped) == (KILLED_RUNS - len(saved), len(saved))
    assert {k: v for k, v in _stamps(out).items() if k in saved} == saved   # none run twice
    pd.testing.assert_frame_equal(non_timing(runner.read_runs(out)), clean)
    assert not (out / lock.LOCK).exists() and not list((out / "runs").glob(".*.tmp"))


# --------------------------------------------------------------------------- workers, locks

def test_a_dying_worker_costs_only_its_own_runs_and_says_so(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    source = tmp_path / "faults.toml"
    source.write_text(SWEEP)
    assert main(["compare", str(source), "--out", str(tmp_path / "out"), "--jobs", "2",
                 "--batch-size", "3", "--no-progress", "-q"]) == 0
    said = capsys.readouterr().err.strip().splitlines()
    assert said and all(line.startswith("qpformation: warning: a worker process died")
                        for line in said), said
    assert any("it is a failed row" in line for line in said), said
    runs = runner.read_runs(tmp_path / "out")
    rows = runs[runs["controller"] == "test-dies-on-big-teams"]
    big = rows["robots"] >= 11
    assert big.any() and (~big).any()
    assert (rows.loc[big, "status"] == "error").all()
    assert rows.loc[big, "error"].str.contains("worker process died").all()
    assert (rows.loc[~big, "status"] == "ok").all()
    assert (runs[runs["controller"] == "closed-form"]["status"] == "ok").all()
    assert len(list((tmp_path / "out" / "runs").glob("*.json"))) == 16
    assert not (tmp_path / "out" / lock.LOCK).exists()


def test_two_compares_started_at_once_on_one_folder(tmp_path: Path) -> None:
    text = SWEEP.replace('[[controllers]]\nname = "test-dies-on-big-teams"\n', "")
    exp = tmp_path / "two.toml"
    exp.write_text(text)
    clean = runner.compare(exp, tmp_path / "clean", jobs=1, progress=False, figures=False,
                           report=False)
    out = tmp_path / "out"
    procs = [_cli(exp, "--out", out, "--jobs", 1, "-q") for _ in range(2)]
    ends = []
    for proc in procs:
        proc.wait(timeout=300)
        ends.append((proc.returncode, proc.stderr.read().decode() if proc.stderr else ""))
        if proc.stderr:
            proc.stderr.close()
    assert sorted(code for code, _ in ends) == [0, 2], ends
    winner = next(p for p, (code, _) in zip(procs, ends) if code == 0)
    err = next(e for code, e in ends if code == 2).strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    assert f"another compare (process {winner.pid}) is writing this folder" in err[0]
    pd.testing.assert_frame_equal(non_timing(runner.read_runs(out)),
                                  non_timing(runner.read_runs(clean.out)))
    assert not (out / lock.LOCK).exists()


def _snapshot(folder: Path) -> dict[Path, bytes]:
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


_HOLD = """
import fcntl, os, sys, time
fd = os.open(sys.argv[1], os.O_CREAT | os.O_RDWR, 0o644)
fcntl.flock(fd, fcntl.LOCK_EX)
os.write(fd, str(os.getpid()).encode())
print("held", flush=True)
time.sleep(60)
"""


def test_a_folder_another_compare_is_writing_is_refused(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    exp = parse_experiment(SWEEP.replace('[[controllers]]\nname = "test-dies-on-big-teams"\n',
                                         ""), source="faults.toml")
    out = tmp_path / "out"
    runner.compare(exp, out, jobs=1, progress=False, figures=False, report=False)
    holder = subprocess.Popen([sys.executable, "-c", _HOLD, str(out / lock.LOCK)],
                              stdout=subprocess.PIPE)
    try:
        assert holder.stdout is not None and holder.stdout.readline() == b"held\n"
        before = _snapshot(out)
        with pytest.raises(qf.errors.OutputFolderError, match=f"process {holder.pid}"):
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
        if holder.stdout:
            holder.stdout.close()
    # the holder is gone: its lock file is stale (held by nobody), taken over and removed
    assert (out / lock.LOCK).exists()
    res = runner.compare(exp, out, jobs=1, force=True, progress=False, figures=False,
                         report=False)
    assert res.ran == 8 and not (out / lock.LOCK).exists()


def test_a_stale_lock_with_a_living_process_id_is_taken(tmp_path: Path) -> None:
    """A lock file nobody holds is stale even if its process id now names a live process."""
    exp = parse_experiment(SWEEP.replace('[[controllers]]\nname = "test-dies-on-big-teams"\n',
                                         ""), source="faults.toml")
    out = tmp_path / "out"
    out.mkdir()
    (out / lock.LOCK).write_text(str(os.getppid()))   # a killed compare's, pid reused
    res = runner.compare(exp, out, jobs=1, progress=False, figures=False, report=False)
    assert res.ran == 8 and not (out / lock.LOCK).exists()


# --------------------------------------------------------------------------- damaged files

def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2])


def _edit_row(change: Any) -> Any:
    def edit(p: Path) -> None:
        doc = json.loads(p.read_text())
        change(doc["row"])
        p.write_text(json.dumps(doc))
    return edit


def _other_run(p: Path) -> None:
    other = sorted(p.parent.glob("*.json"))[0]
    p.write_text(other.read_text())


DAMAGE = {
    "truncated": _truncate,
    "blank": lambda p: p.write_text(""),
    "binary": lambda p: p.write_bytes(b"\x00\xff\xfe garbage"),
    "garbage-row": _edit_row(lambda row: row.update(instance="seven")),
    "stray-column": _edit_row(lambda row: row.update(bogus=1.0)),
    "text-in-a-metric": _edit_row(lambda row: row.update(max_g="high")),
    "missing-column": _edit_row(lambda row: row.pop("status")),
    "unknown-status": _edit_row(lambda row: row.update(status="maybe")),
    "another-run": _other_run,
    "row-not-a-table": lambda p: p.write_text(json.dumps(
        {**json.loads(p.read_text()), "row": [1, 2, 3]})),
}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_a_damaged_run_file_is_run_again_and_the_rest_kept(tmp_path: Path, damage: str
                                                            ) -> None:
    ex = parse_experiment(SWEEP.replace('[[controllers]]\nname = "test-dies-on-big-teams"\n',
                                        ""))
    out = tmp_path / "out"
    clean = non_timing(runner.compare(ex, out, jobs=1, progress=False, figures=False,
                                      report=False).runs)
    victim = _run_files(out)[3]
    DAMAGE[damage](victim)
    kept = {k: v for k, v in _stamps(out).items() if k != victim.name}
    res = runner.compare(ex, out, jobs=1, resume=True, progress=False, figures=False,
                         report=False)
    assert (res.ran, res.skipped) == (1, 7)
    assert runner.read_run(victim, ex.fingerprint()) is not None            # whole again
    assert {k: v for k, v in _stamps(out).items() if k != victim.name} == kept
    pd.testing.assert_frame_equal(non_timing(res.runs), clean)


@pytest.mark.parametrize("damage", ["truncated", "missing"])
def test_a_damaged_trajectory_file_is_run_again(tmp_path: Path, damage: str) -> None:
    """A single-instance experiment keeps each run's trajectories: damaged, it is redone."""
    text = """
[experiment]
name = "one"
[scenario]
builtin = "paper_line"
duration = 4.0
[[controllers]]
name = "closed-form"
[[controllers]]
name = "qp-exact"
"""
    ex = parse_experiment(text)
    out = tmp_path / "out"
    runner.compare(ex, out, jobs=1, progress=False, figures=False, report=False)
    npz = sorted((out / "runs").glob("*.npz"))[1]
    if damage == "missing":
        npz.unlink()
    else:
        _truncate(npz)
    res = runner.compare(ex, out, jobs=1, resume=True, progress=False, figures=False,
                         report=False)
    assert (res.ran, res.skipped) == (1, 1)
    qf.SimResult.load(npz)


def test_a_damaged_table_of_a_finished_folder(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    ex = parse_experiment(SWEEP.replace('[[controllers]]\nname = "test-dies-on-big-teams"\n',
                                        ""), source="faults.toml")
    out = tmp_path / "out"
    runner.compare(ex, out, jobs=1, progress=False, figures=False, report=False)
    table = (out / "runs.csv").read_text()
    (out / "runs.csv").write_text('"unclosed,quote\n1,2,3,4\n')
    with pytest.raises(qf.errors.OutputFolderError, match="runs.csv.*--resume writes the tables"):
        runner.compare(ex, out, jobs=1, progress=False)
    res = runner.compare(ex, out, jobs=1, resume=True, progress=False, figures=False,
                         report=False)
    assert (res.ran, res.skipped) == (0, 8) and (out / "runs.csv").read_text() == table


def _small() -> Any:
    return parse_experiment(SWEEP.replace('[[controllers]]\nname = "test-dies-on-big-teams"\n',
                                          ""), source="faults.toml")


@pytest.mark.parametrize("text", ["{not json", "[1, 2]"], ids=["not-json", "a-list"])
def test_a_damaged_experiment_json_is_named_and_force_moves_it_aside(tmp_path: Path,
                                                                     text: str) -> None:
    ex = _small()
    out = tmp_path / "out"
    runner.compare(ex, out, jobs=1, progress=False, figures=False, report=False)
    (out / "experiment.json").write_text(text)
    for resume in (False, True):
        with pytest.raises(qf.errors.OutputFolderError, match="its experiment.json is damaged"):
            runner.compare(ex, out, jobs=1, resume=resume, progress=False)
    res = runner.compare(ex, out, jobs=1, force=True, progress=False, figures=False,
                         report=False)
    assert res.ran == 8 and (res.moved_to / "experiment.json").read_text() == text


def test_an_experiment_json_with_a_run_count_that_is_not_one(tmp_path: Path) -> None:
    ex = _small()
    out = tmp_path / "out"
    runner.compare(ex, out, jobs=1, progress=False, figures=False, report=False)
    meta = json.loads((out / "experiment.json").read_text())
    (out / "experiment.json").write_text(json.dumps({**meta, "runs": "x"}))
    assert not runner.inspect_folder(out).complete          # not a ValueError
    with pytest.raises(qf.errors.OutputFolderError, match="holds 8 of 8 runs"):
        runner.compare(ex, out, jobs=1, progress=False)
    assert runner.compare(ex, out, jobs=1, resume=True, progress=False, figures=False,
                          report=False).ran == 0


def test_a_folder_named_like_the_lock(tmp_path: Path) -> None:
    ex = _small()
    out = tmp_path / "out"
    (out / lock.LOCK).mkdir(parents=True)
    with pytest.raises(qf.errors.OutputFolderError, match=r"not results of qpformation compare "
                                                   r"\(\.compare\.lock\)"):
        runner.compare(ex, out, jobs=1, progress=False)


def test_a_run_folder_whose_run_json_is_not_a_table(tmp_path: Path) -> None:
    ex = _small()
    (tmp_path / "one").mkdir()
    (tmp_path / "one" / "run.json").write_text("[1, 2]")
    with pytest.raises(qf.errors.OutputFolderError, match="holds another run"):
        single.run_single(ex, "closed-form", 1, tmp_path / "one")


def test_a_disk_that_fills_up_mid_run(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ex = _small()
    out = tmp_path / "out"
    real = runner.write_run

    def full_after_three(runs_dir: Path, *args: Any) -> None:
        if len(list(runs_dir.glob("*.json"))) == 3:
            raise OSError(28, "No space left on device", str(runs_dir / "x.json"))
        real(runs_dir, *args)

    monkeypatch.setattr(runner, "write_run", full_after_three)
    with pytest.raises(qf.errors.OutputFolderError) as info:
        runner.compare(ex, out, jobs=1, progress=False, figures=False, report=False)
    msg = str(info.value)
    assert "No space left on device" in msg and "3 of 8 runs are saved" in msg
    assert msg.endswith(f"finish with: qpformation compare faults.toml --out {out} --resume")
    assert not (out / lock.LOCK).exists()
    monkeypatch.setattr(runner, "write_run", real)
    res = runner.compare(ex, out, jobs=1, resume=True, progress=False, figures=False,
                         report=False)
    assert (res.ran, res.skipped) == (5, 3)


# --------------------------------------------------------------------------- Dask

@pytest.fixture
def dask_scheduler(tmp_path: Path) -> Iterator[tuple[str, subprocess.Popen[bytes]]]:
    """A Dask scheduler and one worker, each a process of its own: its address and process."""
    import distributed

    file = tmp_path / "scheduler.json"
    logs = open(tmp_path / "dask.log", "wb")
    scheduler = subprocess.Popen(
        [sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
         "--port", "0", "--no-dashboard", "--scheduler-file", str(file)], env=ENV,
        stdout=logs, stderr=logs)
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not (file.exists() and file.stat().st_size):
            assert scheduler.poll() is None and time.monotonic() < deadline, "no scheduler"
            time.sleep(0.05)
        address = json.loads(file.read_text())["address"]
        worker = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
             "--nworkers", "1", "--no-dashboard", "--death-timeout", "10"], env=ENV,
            stdout=logs, stderr=logs)
        with distributed.Client(address, timeout=30) as client:
            client.wait_for_workers(1, timeout=60)
        yield address, scheduler
    finally:
        for proc in (worker, scheduler):
            if proc is not None and proc.poll() is None:
                proc.kill()
            if proc is not None:
                proc.wait()
        logs.close()


def test_losing_the_dask_scheduler_mid_run(
        tmp_path: Path, killed: tuple[Path, Any, pd.DataFrame],
        dask_scheduler: tuple[str, subprocess.Popen[bytes]],
        capsys: pytest.CaptureFixture[str]) -> None:
    exp, experiment, clean = killed
    address, scheduler = dask_scheduler
    out = tmp_path / "out"
    proc = _cli(exp, "--out", out, "--scheduler", address, "--batch-size", 3)
    try:
        _wait_for_runs(proc, out, 6)
        assert proc.poll() is None, "the compare ended before its scheduler was killed"
        scheduler.kill()
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        err = proc.stderr.read().decode().strip().splitlines() if proc.stderr else []
        if proc.stderr:
            proc.stderr.close()
    command = f"qpformation compare {shlex.quote(str(exp))} --out {shlex.quote(str(out))} " \
              "--resume"
    assert proc.returncode == 2 and len(err) == 1, err
    assert err[0].startswith(f"qpformation: error: lost the Dask scheduler {address} mid-run")
    assert err[0].endswith(f"finish them with: {command}") and "Traceback" not in err[0]
    saved = _stamps(out)
    assert 6 <= len(saved) < KILLED_RUNS and f"{len(saved)} of {KILLED_RUNS} runs" in err[0]
    _all_whole(experiment, out)
    assert json.loads((out / "experiment.json").read_text())["complete"] is False
    assert not (out / lock.LOCK).exists()
    # the command it gives, here, with no scheduler
    assert main(shlex.split(command)[1:] + ["-q"]) == 0
    capsys.readouterr()
    assert {k: v for k, v in _stamps(out).items() if k in saved} == saved
    pd.testing.assert_frame_equal(non_timing(runner.read_runs(out)), clean)
    assert json.loads((out / "experiment.json").read_text())["complete"] is True


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture
def not_a_scheduler() -> Iterator[str]:
    """The address of a server that answers every connection with bytes Dask cannot read."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    server.settimeout(0.2)
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except OSError:
                continue
            with conn:
                conn.sendall(b"HTTP/1.1 400 Bad Request\r\n\r\n" * 8)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    finally:
        stop.set()
        thread.join()
        server.close()


@pytest.mark.parametrize("where", ["nothing-listens", "not-a-scheduler"])
def test_a_scheduler_that_does_not_answer_fails_in_one_line(
        tmp_path: Path, killed: tuple[Path, Any, pd.DataFrame], not_a_scheduler: str,
        where: str) -> None:
    exp, _, _ = killed
    address = {"nothing-listens": f"tcp://127.0.0.1:{_free_port()}",
               "not-a-scheduler": not_a_scheduler}[where]
    # it gives up after CONNECT_TIMEOUT (5 s); the subprocess's own timeout catches a hang
    done = subprocess.run([sys.executable, "-m", "qpformation", "compare", str(exp), "--out",
                           str(tmp_path / "out"), "--scheduler", address], env=ENV,
                          capture_output=True, text=True, timeout=120)
    err = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(err) == 1, done.stderr
    assert err[0].startswith(f"qpformation: error: --scheduler {address}: cannot connect")
    assert not (tmp_path / "out").exists()


class _RegisterTestControllers(WorkerPlugin):  # type: ignore[misc]
    """A Dask worker plugin: importing this module registers the test's controllers there.

    Every worker runs it when it starts, a worker restarted after a death too.
    """

    def setup(self, worker: Any) -> None:
        """Nothing to do: unpickling the plugin imported this module."""


def test_a_run_that_kills_its_dask_worker_fails_alone(tmp_path: Path) -> None:
    """Instance 0 of four (12 robots) kills its worker: its chunk is run again run by run."""
    import dask
    import distributed

    exp = parse_experiment(SWEEP.replace("instances = 8", "instances = 4"), source="f.toml")
    assert [exp.scenario(k).network.n >= 11 for k in range(4)] == [True, False, False, False]
    # a task is failed at its first dead worker, and only the task running there dies with it
    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.worker-saturation": 1.0}), \
            distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                                     dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        client.register_plugin(_RegisterTestControllers(), name="test-controllers")
        res = runner.compare(exp, tmp_path / "out", scheduler=cluster.scheduler_address,
                             batch_size=2, progress=False, figures=False, report=False)
    status = dict(zip(zip(res.runs["instance"], res.runs["controller"]), res.runs["status"]))
    dies = "test-dies-on-big-teams"
    assert status == {**{(k, "closed-form"): "ok" for k in range(4)},
                      (0, dies): "error", (1, dies): "ok", (2, dies): "ok", (3, dies): "ok"}
    error = res.runs.set_index(["instance", "controller"]).loc[(0, dies), "error"]
    assert error == "the Dask worker died while simulating this run, on every retry"
