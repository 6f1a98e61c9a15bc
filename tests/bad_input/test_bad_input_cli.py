"""Bad command lines: each is one line on stderr, exit status 2, no traceback, nothing written."""

from __future__ import annotations

import subprocess
import sys

import pytest

BAD = [
    ([], "required: COMMAND"),
    (["frobnicate"], "invalid choice: 'frobnicate'"),
    (["compare"], "required: EXPERIMENT, --out"),
    (["compare", "paper"], "required: --out"),
    (["compare", "nosuch", "--out", "{tmp}/a"], "unknown experiment 'nosuch'"),
    (["compare", "paper", "--out", "{tmp}/a", "--jobs", "0"], "jobs must be a positive"),
    (["compare", "paper", "--out", "{tmp}/a", "--jobs", "abc"], "--jobs: invalid int"),
    (["compare", "paper", "--out", "{tmp}/a", "--batch-size", "0"], "batch_size must be"),
    (["compare", "paper", "--out", "{tmp}/a", "--resume", "--force"],
     "--force: not allowed with argument --resume"),
    (["compare", "paper", "--out", "{tmp}/a", "--scheduler", "nonsense"],
     "not a scheduler address"),
    (["compare", "paper", "--out", "{tmp}/a", "--scheduler", "tcp://x:1", "--jobs", "2"],
     "--jobs does not apply with --scheduler"),
    (["compare", "{tmp}/missing.toml", "--out", "{tmp}/a"], "missing.toml"),
    (["run", "paper", "--instance", "3"], "--instance does not apply"),
    (["run", "sweep", "--instance", "999999"], "instance must be an integer in [0, 199]"),
    (["run", "paper", "--controller", "nope"], "--controller 'nope' is not in the experiment"),
    (["run", "paper", "--video", "{tmp}/out.avi"], "give a .gif or .mp4 file"),
    (["run", "/etc/hostname"], "not a TOML file"),
    (["bench", "--sizes", "0"], "--sizes: team sizes must be at least 1"),
    (["bench", "--repeats", "0"], "--repeats must be at least 1"),
    (["bench", "--sizes", "x"], "--sizes: invalid int"),
    (["list", "--bogus"], "unrecognized arguments: --bogus"),
    # found by a hostile sweep
    (["compare", "paper", "--out", ""], "out must be a folder's path, got ''"),
    (["compare", "paper", "--out", "/proc/qpformation-out"], "/proc/qpformation-out: cannot "
                                                             "write there"),
    (["compare", "paper", "--out", "{tmp}/a", "--jobs", "100000"],
     "jobs = 100000: more worker processes than"),
    (["compare", "/dev/zero", "--out", "{tmp}/a"], "/dev/zero: not a TOML file (not a regular"),
    (["run", "paper", "--controller", ""], "--controller '' is not in the experiment"),
    (["run", "paper", "--video", "{tmp}/nowhere/run.gif"], "nowhere' does not exist"),
    (["--version", "extra"], "invalid choice: 'extra'"),
    (["--version", "list"], "--version takes no command"),
]


@pytest.mark.parametrize("args,says", BAD, ids=[" ".join(a) or "(none)" for a, _ in BAD])
def test_bad_command_line(tmp_path, args, says):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in args]
    done = subprocess.run([sys.executable, "-m", "qpformation", *argv], capture_output=True,
                          text=True, timeout=120, cwd=tmp_path)
    err = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stderr
    assert len(err) == 1, done.stderr
    assert "Traceback" not in done.stderr and says in err[0]
    assert err[0].startswith("qpformation")
    assert not (tmp_path / "a").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_an_experiment_file_over_the_size_limit(tmp_path, monkeypatch, capsys):
    from qpformation.cli import main
    from qpformation.experiment import SHIPPED_DIR

    p = tmp_path / "big.toml"
    p.write_text((SHIPPED_DIR / "paper.toml").read_text() + "#" * 4096)
    monkeypatch.setattr("qpformation.limits.MAX_EXPERIMENT_BYTES", 4096)
    assert main(["compare", str(p), "--out", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "big.toml: an experiment file of more than 4 KiB" in err[0]
    assert "MAX_EXPERIMENT_BYTES" in err[0] and not (tmp_path / "a").exists()
