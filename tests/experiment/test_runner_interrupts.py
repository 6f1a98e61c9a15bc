"""compare under Ctrl-C, a disk that fills, a folder made read-only, run files removed.

Each fault is injected at every write ``k`` of a small comparison (the writes are
counted where every one of them ends: ``os.fsync`` in ``atomic_write``), or, for
Ctrl-C, sent at seeded random moments of a ``qpformation compare`` process, start-up
included, with ``--jobs 1`` and ``--jobs 2``. Each ends with one line, nothing saved
lost, the folder left unfinished, and ``--resume`` giving a ``runs.csv`` equal to an
uninterrupted run's (but for the wall-clock columns).
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from support import non_timing

import qpformation as qf
from qpformation.cli import main
from qpformation.experiment import comparison as runner
from qpformation.experiment import lock, parse_experiment

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}

SMALL = """
[experiment]
name = "writes"
seed = 3

[scenario]
builtin = "random_tree"
goal_distance = 2.0
duration = 1.0
dt = 0.05

[sweep]
instances = 3
robots = [3, 5]

[[controllers]]
name = "closed-form"
"""

#: 60 runs (a few seconds here): a Ctrl-C lands in start-up, a run or the tables.
LONG = """
[experiment]
name = "ctrl-c"
seed = 11

[scenario]
builtin = "random_tree"
goal_distance = 2.0
duration = 6.0
dt = 0.05

[sweep]
instances = 30
robots = [4, 10]

[sweep.faults]
count = 1
start = [0.5, 3.0]
duration = [0.5, 2.0]

[[controllers]]
name = "closed-form"

[[controllers]]
name = "qp-osqp"
"""


def _compare(exp: Any, out: Path, **kw: Any) -> Any:
    return runner.compare(exp, out, jobs=1, progress=False, figures=False, report=False, **kw)


@pytest.fixture(scope="module")
def small(tmp_path_factory: pytest.TempPathFactory) -> tuple[Any, pd.DataFrame, int]:
    """The small experiment, its clean rows, and how many files its comparison writes."""
    folder = tmp_path_factory.mktemp("small")
    exp = parse_experiment(SMALL, source=str(folder / "writes.toml"))
    count = [0]
    real = os.fsync

    def counted(fd: int) -> None:
        count[0] += 1
        real(fd)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(os, "fsync", counted)
        clean = _compare(exp, folder / "clean")
    assert clean.ran == 3
    return exp, non_timing(runner.read_runs(clean.out)), count[0]


class Disk:
    """Faults of the disk under ``out``, from its ``k``-th write on.

    ``kind``: ``"full"`` (that write and every later one: ``ENOSPC``), ``"read-only"``
    (from then on nothing under ``out`` can be created, replaced, renamed or removed:
    ``EACCES``; the tests run as any user, root included), ``"delete"`` (the first two
    run files there are removed at that write).
    """

    def __init__(self, mp: pytest.MonkeyPatch, out: Path, k: int, kind: str):
        self.out, self.k, self.kind, self.writes, self.on = str(out), k, kind, 0, False
        self.deleted = 0
        real_fsync = os.fsync

        def fsync(fd: int) -> None:
            self.writes += 1
            if self.writes == self.k:
                self.on = True
                if kind == "delete":
                    for p in sorted(Path(self.out, "runs").glob("*.json"))[:2]:
                        p.unlink()
                        self.deleted += 1
            if self.on and kind == "full":
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            real_fsync(fd)

        mp.setattr(os, "fsync", fsync)
        if kind != "read-only":
            return
        for name in ("replace", "rename", "unlink", "mkdir", "chmod", "rmdir"):
            mp.setattr(os, name, self._guard(getattr(os, name)))
        real_open = os.open

        def open_(path: Any, flags: int, *args: Any, **kw: Any) -> int:
            if flags & (os.O_CREAT | os.O_WRONLY | os.O_RDWR):
                self._check(path)
            return real_open(path, flags, *args, **kw)

        mp.setattr(os, "open", open_)

    def _check(self, *paths: Any) -> None:
        if self.on and any(os.fspath(p).startswith(self.out) for p in paths
                           if isinstance(p, (str, os.PathLike))):
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), os.fspath(paths[0]))

    def _guard(self, real: Callable[..., Any]) -> Callable[..., Any]:
        def guarded(*args: Any, **kw: Any) -> Any:
            self._check(*args[:2])
            return real(*args, **kw)
        return guarded


def _whole(exp: Any, out: Path) -> int:
    """Every file left is whole; nothing temporary, no lock; how many runs are saved."""
    fp = exp.fingerprint()
    runs = sorted((out / "runs").glob("*.json")) if (out / "runs").is_dir() else []
    for p in runs:
        assert runner.read_run(p, fp) is not None, p.name
    if (out / "experiment.json").exists():
        json.loads((out / "experiment.json").read_text())
    return len(runs)


def _check_fault(exp: Any, clean: pd.DataFrame, out: Path, runs: int, message: str,
                 deleted: int) -> None:
    """The one-line message of a fault, what it left, and ``--resume`` after it."""
    assert "\n" not in message and message.startswith(f"--out {out}: "), message
    assert message.endswith(f"--out {out} --resume"), message
    saved = _whole(exp, out)
    if deleted:
        assert f"{deleted} run file{'s' * (deleted > 1)} went missing" in message, message
    else:
        assert f"{saved} of {runs} runs are saved there" in message, message
    meta = out / "experiment.json"
    assert not meta.exists() or json.loads(meta.read_text())["complete"] is False
    res = _compare(exp, out, resume=True)
    assert res.ran == runs - saved
    pd.testing.assert_frame_equal(non_timing(runner.read_runs(out)), clean)
    assert not (out / lock.LOCK).exists() and not list(out.rglob(".*.tmp"))
    assert json.loads(meta.read_text())["complete"] is True


@pytest.mark.parametrize("kind", ["full", "read-only", "delete"])
def test_a_fault_at_every_write_loses_nothing_and_resume_equals_a_clean_run(
        tmp_path: Path, small: tuple[Any, pd.DataFrame, int], kind: str) -> None:
    exp, clean, writes = small
    for k in range(1, writes + 1):
        out = tmp_path / f"{kind}-{k}"
        with pytest.MonkeyPatch.context() as mp:
            disk = Disk(mp, out, k, kind)
            try:
                _compare(exp, out)
            except qf.errors.OutputFolderError as exc:
                message = str(exc)
            else:                       # only a deletion before the first run is saved
                assert kind == "delete" and not disk.deleted, k
                continue
        _check_fault(exp, clean, out, 3, message, disk.deleted)


def test_a_full_disk_while_figures_and_report_are_written_is_one_line(
        tmp_path: Path, small: tuple[Any, pd.DataFrame, int],
        capsys: pytest.CaptureFixture[str]) -> None:
    """The command, with its figures and report: the disk fills at a seeded figure write."""
    exp, clean, writes = small
    source = tmp_path / "writes.toml"
    source.write_text(SMALL)
    out = tmp_path / "out"
    k = writes - 1 + int(np.random.default_rng(5).integers(1, 4))   # after the tables
    with pytest.MonkeyPatch.context() as mp:
        Disk(mp, out, k, "full")
        code = main(["compare", str(source), "--out", str(out), "--jobs", "1",
                     "--no-progress", "-q"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("qpformation: error: "), err
    assert ".png" in err[0] or "report.html" in err[0], err
    _check_fault(exp, clean, out, 3, err[0].removeprefix("qpformation: error: "), 0)


def test_what_a_killed_write_left_is_removed(tmp_path: Path,
                                             small: tuple[Any, pd.DataFrame, int]) -> None:
    exp, clean, _ = small
    for action in ("fresh", "resume"):
        out = tmp_path / action
        (out / "runs").mkdir(parents=True)
        if action == "resume":
            with pytest.MonkeyPatch.context() as mp:
                Disk(mp, out, 4, "full")
                with pytest.raises(qf.errors.OutputFolderError):
                    _compare(exp, out)
        left = [out / ".fig7_y.png.k2x9.tmp", out / "runs" / ".00001-00-closed-form.json.a.tmp"]
        for p in left:
            p.write_bytes(b"")
        _compare(exp, out, resume=action == "resume")
        assert not any(p.exists() for p in left), action
        pd.testing.assert_frame_equal(non_timing(runner.read_runs(out)), clean)


def test_the_lock_without_flock(tmp_path: Path, small: tuple[Any, pd.DataFrame, int],
                                monkeypatch: pytest.MonkeyPatch) -> None:
    """Where ``flock`` does not exist, a lock is the process id of a living compare."""
    exp, clean, _ = small
    monkeypatch.setattr(lock, "fcntl", None)
    out = tmp_path / "out"
    out.mkdir()
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / lock.LOCK).write_text(str(other.pid))
        with pytest.raises(qf.errors.OutputFolderError,
                           match=f"another compare \\(process {other.pid}\\)"):
            _compare(exp, out)
        assert sorted(p.name for p in out.iterdir()) == [lock.LOCK]     # nothing touched
    finally:
        other.kill()
        other.wait()
    _compare(exp, out)                       # its process is gone: the lock is stale
    pd.testing.assert_frame_equal(non_timing(runner.read_runs(out)), clean)
    assert not (out / lock.LOCK).exists()
    (out / lock.LOCK).write_text(str(os.getpid()))     # our own id, left by ourselves
    assert _compare(exp, out).up_to_date


# --------------------------------------------------------------------------- Ctrl-C


#: 40 loops of OSQP solves, each sent one SIGINT by a forked process at a seeded moment.
_OSQP_LOOPS = """
import os, signal, time
import numpy as np
from qpformation.qp.osqp_ import OSQPBackend
be = OSQPBackend()
P, q = np.eye(2), np.array([-1.0, -2.0])
A, b = np.array([[1.0, 1.0], [1.0, -1.0]]), np.array([0.5, 0.2])
rng = np.random.default_rng(7)
swallowed = 0
for _ in range(40):
    delay = float(rng.uniform(0.001, 0.01))
    parent = os.getpid()
    child = os.fork()
    if child == 0:                           # the sender: no thread of this process
        time.sleep(delay)
        os.kill(parent, signal.SIGINT)
        os._exit(0)
    try:
        with be.silenced():
            for _ in range(3000):
                be.solve(P, q, A, b, key=1)
        swallowed += 1
    except KeyboardInterrupt:
        pass
    finally:
        os.waitpid(child, 0)
print("swallowed", swallowed)
"""


def test_osqp_cannot_swallow_a_ctrl_c() -> None:
    """A SIGINT that lands while OSQP solves (its own handler installed) still interrupts.

    In a process of its own, as the command runs its solves (the test process has
    threads of other tests, which the signal could reach instead: the gap
    ``qpformation._signals`` states). Without the signal held back around the solves
    OSQP took it in about one loop in seven, and that loop ran to its end.
    """
    out = subprocess.run([sys.executable, "-c", _OSQP_LOOPS], capture_output=True,
                         text=True, timeout=600, check=True).stdout
    assert out.split() == ["swallowed", "0"]


@pytest.fixture(scope="module")
def long(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Any, pd.DataFrame]:
    folder = tmp_path_factory.mktemp("long")
    source = folder / "ctrl-c.toml"
    source.write_text(LONG)
    exp = parse_experiment(LONG, source=str(source))
    clean = _compare(exp, folder / "clean")
    return source, exp, non_timing(runner.read_runs(clean.out))


_RNG = np.random.default_rng(20261218)
#: When Ctrl-C lands [s after the process starts]: start-up (imports, about 4 s here)
#: and the runs, for one and two worker processes.
MOMENTS = [(jobs, float(d)) for jobs in (1, 2) for d in sorted(_RNG.uniform(0.1, 7.0, 3))]


@pytest.mark.parametrize("jobs,delay", MOMENTS, ids=[f"jobs-{j}-at-{d:.2f}s" for j, d in MOMENTS])
def test_ctrl_c_at_any_moment_is_one_line_and_exit_130(
        tmp_path: Path, long: tuple[Path, Any, pd.DataFrame], jobs: int, delay: float) -> None:
    source, exp, clean = long
    out = tmp_path / "out"
    # a session of its own: Ctrl-C reaches the whole process group, as a terminal does
    proc = subprocess.Popen([sys.executable, "-m", "qpformation", "compare", str(source),
                             "--out", str(out), "--jobs", str(jobs), "--batch-size", "2",
                             "--no-progress", "-q"], env=ENV, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True)
    try:
        time.sleep(delay)
        alive = proc.poll() is None
        os.killpg(proc.pid, signal.SIGINT)
        _, err_bytes = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = err_bytes.decode().strip().splitlines()
    assert alive, f"the compare ended before Ctrl-C: {err}"
    assert proc.returncode == 130 and len(err) == 1, (proc.returncode, err)
    assert err[0].startswith("qpformation: interrupted"), err
    saved = _whole(exp, out)
    assert not (out / lock.LOCK).exists()
    res = _compare(exp, out, resume=True)
    assert res.ran == 60 - saved
    pd.testing.assert_frame_equal(non_timing(runner.read_runs(out)), clean)
