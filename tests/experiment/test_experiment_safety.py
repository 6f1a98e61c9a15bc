"""Nothing lost: every way ``compare`` and ``run`` meet a folder that already holds files.

Each case takes a byte-for-byte snapshot of every file under the test's folder before
the command and checks that those files are still there, unchanged, after it.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import qpformation as qf
from qpformation.cli import main
from qpformation.experiment import comparison as runner
from qpformation.experiment import parse_experiment

ROOT = Path(__file__).resolve().parents[2]

SWEEP = """
[experiment]
name = "small-sweep"
seed = 3

[scenario]
builtin = "random_tree"
duration = 3.0
dt = 0.05
goal_distance = 1.5

[sweep]
instances = 3
robots = [4, 6]

[[controllers]]
name = "closed-form"
"""

OTHER = SWEEP.replace('name = "small-sweep"', 'name = "other"').replace("seed = 3", "seed = 4")


def snapshot(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (relative path -> content)."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


def assert_kept(before: dict[str, bytes], root: Path) -> None:
    """Every file of ``before`` is still under ``root`` with the same bytes."""
    after = snapshot(root)
    missing = sorted(set(before) - set(after))
    assert not missing, f"lost: {missing}"
    changed = sorted(k for k in before if after[k] != before[k])
    assert not changed, f"changed: {changed}"


def write(tmp_path: Path, text: str, name: str) -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def one_line_error(capsys: pytest.CaptureFixture[str], code: int, *parts: str) -> str:
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("qpformation: error: "), err
    for part in parts:
        assert part in lines[0], (part, lines[0])
    return lines[0]


def compare_cli(exp: Path, out: Path, *flags: str) -> int:
    return main(["compare", str(exp), "--out", str(out), "--jobs", "1", "--no-progress",
                 *flags])


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One finished comparison of SWEEP (``sweep.toml`` and ``out/``), made once."""
    base = tmp_path_factory.mktemp("finished")
    exp = write(base, SWEEP, "sweep.toml")
    assert compare_cli(exp, base / "out") == 0
    return base


@pytest.fixture
def done(tmp_path: Path, finished: Path) -> tuple[Path, Path, dict[str, bytes]]:
    """A copy of the finished comparison in tmp_path/out, and the snapshot of tmp_path."""
    shutil.copy2(finished / "sweep.toml", tmp_path / "sweep.toml")
    shutil.copytree(finished / "out", tmp_path / "out")
    return tmp_path / "sweep.toml", tmp_path / "out", snapshot(tmp_path)


def test_another_experiments_results_are_refused(
        tmp_path: Path, done: tuple[Path, Path, dict[str, bytes]],
        capsys: pytest.CaptureFixture[str]) -> None:
    _, out, before = done
    other = write(tmp_path, OTHER, "other.toml")
    before = snapshot(tmp_path)
    capsys.readouterr()
    line = one_line_error(capsys, compare_cli(other, out), "another experiment definition",
                          "'small-sweep'", "--force moves them to", "nothing was changed")
    assert "out.old-1" in line
    one_line_error(capsys, compare_cli(other, out, "--resume"), "another experiment")
    assert_kept(before, tmp_path)
    assert snapshot(tmp_path) == before


def test_files_that_are_not_results_are_refused_even_with_force(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    exp = write(tmp_path, SWEEP, "sweep.toml")
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("my notes")
    (out / "fig7_y.png").write_bytes(b"\x89PNG not mine?")
    before = snapshot(tmp_path)
    for flags in ((), ("--resume",), ("--force",)):
        one_line_error(capsys, compare_cli(exp, out, *flags), "not results", "notes.txt",
                       "nothing was changed")
    assert snapshot(tmp_path) == before
    assert not (out / "runs").exists()


def test_an_unfinished_folder_is_not_replaced_without_resume(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    exp = write(tmp_path, SWEEP, "sweep.toml")
    out = tmp_path / "out"
    runner.compare(exp, out, jobs=1, progress=False)
    (out / "runs.csv").unlink()           # as after an interruption: runs but no tables
    victim = sorted((out / "runs").glob("*.json"))[0]
    victim.unlink()
    before = snapshot(tmp_path)
    one_line_error(capsys, compare_cli(exp, out), "holds 2 of 3 runs", "--resume runs the "
                   "other 1", "--force moves them")
    assert snapshot(tmp_path) == before
    assert compare_cli(exp, out, "--resume") == 0
    assert "1 runs in" in capsys.readouterr().out
    kept = {k: v for k, v in before.items() if k.startswith("out/runs/")}
    assert_kept(kept, tmp_path)


def test_the_same_complete_experiment_twice_is_up_to_date_and_touches_nothing(
        tmp_path: Path, done: tuple[Path, Path, dict[str, bytes]],
        capsys: pytest.CaptureFixture[str]) -> None:
    exp, out, before = done
    mtimes = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*")}
    capsys.readouterr()
    assert compare_cli(exp, out) == 0
    printed = capsys.readouterr().out
    assert "up to date" in printed and "nothing was run or written" in printed
    assert "metric" in printed  # the comparison table, from the stored results
    assert snapshot(tmp_path) == before
    assert {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*")} == mtimes


def test_force_moves_the_old_results_aside_after_every_check(
        tmp_path: Path, done: tuple[Path, Path, dict[str, bytes]],
        capsys: pytest.CaptureFixture[str]) -> None:
    _, out, _ = done
    other = write(tmp_path, OTHER, "other.toml")
    before = snapshot(tmp_path)
    # a check that fails (a bad scheduler) moves nothing
    one_line_error(capsys, main(["compare", str(other), "--out", str(out), "--force",
                                 "--scheduler", "tcp://127.0.0.1:1", "--no-progress"]),
                   "--scheduler")
    assert snapshot(tmp_path) == before
    assert compare_cli(other, out, "--force") == 0
    assert "moved the previous results" in capsys.readouterr().out
    aside = tmp_path / "out.old-1"
    moved = {k.replace("out/", "out.old-1/", 1): v for k, v in before.items()
             if k.startswith("out/")}
    assert_kept(moved, tmp_path)
    assert set(runner.read_runs(out)["experiment"]) == {"other"}
    assert set(runner.read_runs(aside)["experiment"]) == {"small-sweep"}
    assert not (out / "distributions.png").exists() or \
        (out / "distributions.png").read_bytes() != (aside / "distributions.png").read_bytes()


def test_an_unreachable_scheduler_fails_before_any_file_is_touched(
        tmp_path: Path, done: tuple[Path, Path, dict[str, bytes]],
        capsys: pytest.CaptureFixture[str]) -> None:
    exp, out, before = done
    (out / "runs.csv").unlink()
    before = snapshot(tmp_path)
    code = main(["compare", str(exp), "--out", str(out), "--resume", "--scheduler",
                 "tcp://127.0.0.1:1", "--no-progress"])
    one_line_error(capsys, code, "--scheduler tcp://127.0.0.1:1")
    assert snapshot(tmp_path) == before
    new = tmp_path / "new"
    code = main(["compare", str(exp), "--out", str(new), "--scheduler", "tcp://127.0.0.1:1"])
    one_line_error(capsys, code, "--scheduler")
    assert not new.exists()


def test_an_unavailable_backend_fails_before_any_file_is_touched(
        tmp_path: Path, done: tuple[Path, Path, dict[str, bytes]],
        monkeypatch: pytest.MonkeyPatch) -> None:
    exp, out, _ = done
    (out / "runs.csv").unlink()
    before = snapshot(tmp_path)
    ex = parse_experiment(SWEEP, source="sweep.toml")

    def missing(self: object) -> None:
        raise qf.errors.BackendNotAvailable("backend 'osqp' is not installed: pip install osqp")

    monkeypatch.setattr(type(ex.controllers[0]), "make", missing)
    with pytest.raises(qf.errors.ExperimentError, match=r"sweep.toml: controllers\[0\] "
                                                 r"\(closed-form\): backend 'osqp'"):
        runner.compare(ex, out, jobs=1, resume=True, progress=False)
    assert snapshot(tmp_path) == before


def test_an_invalid_experiment_fails_before_any_file_is_touched(
        tmp_path: Path, done: tuple[Path, Path, dict[str, bytes]],
        capsys: pytest.CaptureFixture[str]) -> None:
    _, out, _ = done
    bad = write(tmp_path, SWEEP.replace("duration = 3.0", "duration = -3.0"), "bad.toml")
    before = snapshot(tmp_path)
    one_line_error(capsys, compare_cli(bad, out, "--force"), "scenario.duration")
    assert snapshot(tmp_path) == before


def test_a_folder_that_cannot_be_written_fails_before_any_file_is_touched(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    exp = write(tmp_path, SWEEP, "sweep.toml")
    (tmp_path / "file").write_text("x")
    before = snapshot(tmp_path)
    one_line_error(capsys, compare_cli(exp, tmp_path / "file" / "out"), "cannot write there",
                   "is a file")
    one_line_error(capsys, compare_cli(exp, tmp_path / "file"), "cannot write there")
    if os.geteuid() != 0:  # root may write anywhere
        locked = tmp_path / "locked"
        locked.mkdir()
        locked.chmod(0o555)
        try:
            one_line_error(capsys, compare_cli(exp, locked / "out"), "permission denied")
        finally:
            locked.chmod(0o755)
    assert_kept(before, tmp_path)
    assert snapshot(tmp_path) == before


def test_ctrl_c_keeps_every_finished_run_and_says_how_to_resume(tmp_path: Path) -> None:
    text = """
[experiment]
name = "long"
[scenario]
builtin = "paper_line"
duration = 20.0
[sweep]
instances = 40
perturb = 0.05
[[controllers]]
name = "closed-form"
"""
    exp = write(tmp_path, text, "long.toml")
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "qpformation", "compare", str(exp),
                             "--out", str(out), "--jobs", "2", "--no-progress"], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True, text=True)
    runs_dir = out / "runs"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if runs_dir.exists() and len(list(runs_dir.glob("*.json"))) >= 3:
            break
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.01)
    else:
        pytest.fail("no run was written within 120 s")
    before = snapshot(tmp_path)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal does on Ctrl-C
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    saved = sorted(runs_dir.glob("*.json"))
    assert stderr.strip() == (f"qpformation: interrupted: {len(saved)} of 40 runs saved; "
                              "rerun with --resume")
    assert "Traceback" not in stderr + stdout
    # the finished runs at the moment of Ctrl-C (not a file being written then)
    assert_kept({k: v for k, v in before.items() if k.startswith("out/runs/")
                 and not k.endswith(".tmp")}, tmp_path)
    for p in saved:
        assert json.loads(p.read_text())["row"]["status"] == "ok"
    assert not list(runs_dir.glob(".*.tmp")) and not (out / "runs.csv").exists()
    res = runner.compare(exp, out, jobs=1, resume=True, progress=False, figures=False,
                         report=False)
    assert (res.skipped, res.ran) == (len(saved), 40 - len(saved))


def test_run_never_writes_into_a_compare_folder(
        tmp_path: Path, done: tuple[Path, Path, dict[str, bytes]],
        capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch) -> None:
    exp, out, before = done
    code = main(["run", str(exp), "--instance", "1", "--out", str(out)])
    one_line_error(capsys, code, "is a compare folder")
    code = main(["run", str(exp), "--instance", "1", "--out", str(out / "one")])
    one_line_error(capsys, code, "is inside the compare folder")
    assert snapshot(tmp_path) == before and not (out / "one").exists()
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(exp), "--instance", "1"]) == 0
    written = tmp_path / "results" / "run-small-sweep-closed-form-1"
    assert (written / "run.json").is_file() and (written / "result.npz").is_file()
    assert_kept(before, tmp_path)
    # a folder holding another run is refused; the same run is replaced
    code = main(["run", str(exp), "--instance", "2", "--out", str(written)])
    one_line_error(capsys, code, "holds another run")
    assert main(["run", str(exp), "--instance", "1", "--out", str(written)]) == 0


def test_no_temporary_file_is_left_behind(
        tmp_path: Path, done: tuple[Path, Path, dict[str, bytes]]) -> None:
    _, out, _ = done
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]
    meta = json.loads((out / "experiment.json").read_text())
    assert meta["complete"] is True and "report.html" in meta["files"]


def test_a_start_killed_before_its_first_file_leaves_a_folder_that_is_reused(
        tmp_path: Path) -> None:
    exp = write(tmp_path, SWEEP, "sweep.toml")
    out = tmp_path / "out"
    (out / "runs").mkdir(parents=True)
    (out / ".experiment.json.abc.tmp").write_text("{")
    assert runner.inspect_folder(out).results == ()
    res = runner.compare(exp, out, jobs=1, progress=False, figures=False, report=False)
    assert res.ran == 3
