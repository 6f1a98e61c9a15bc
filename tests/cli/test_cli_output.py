"""What the command line prints fits a terminal: lines of at most 100 characters, and
``run`` a summary of at most 25 lines."""

from __future__ import annotations

import logging
import re

import pytest

from qpformation import cli

LONG_LABELS = """
[experiment]
name = "wide"
seed = 1
[scenario]
builtin = "paper_line"
duration = 1.0
""" + "".join(f"""
[[controllers]]
name = "qp-exact"
label = "qp-exact-with-a-long-label-{k}"
""" for k in range(7))


def test_run_prints_a_short_summary(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "sweep", "--instance", "7", "--out", "one"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) <= 25, "\n".join(lines)
    assert max(map(len, lines)) <= 100
    assert any(line.startswith("max_g ") for line in lines)
    assert any("one/run.json" in line for line in lines)
    assert not [line for line in lines if re.search(r"\bnan\b", line)]


def test_compare_table_fits_100_columns(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "wide.toml").write_text(LONG_LABELS)
    assert cli.main(["compare", "wide.toml", "--out", "out", "--jobs", "1",
                     "--no-progress"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert max(map(len, lines)) <= 100, max(lines, key=len)
    headers = [line.split()[1:] for line in lines if line.startswith("metric")]
    assert len(headers) >= 2                          # 7 wide columns: more than one block
    assert [c for h in headers for c in h] == [f"qp-exact-with-a-long-label-{k}"
                                               for k in range(7)]


def test_verbose_shows_the_library_log_and_quiet_hides_it(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "paper", "--out", "one"]) == 0
    assert capsys.readouterr().err == ""
    assert cli.main(["run", "paper", "--out", "two", "-v"]) == 0
    err = capsys.readouterr().err
    assert "qpformation: closed-form, instance 0: wrote run.json, result.npz" in err
    assert cli.main(["run", "paper", "--out", "three", "-q"]) == 0
    assert capsys.readouterr() == ("", "")
    with pytest.raises(SystemExit) as stop:
        cli.main(["run", "paper", "-q", "-v"])
    assert stop.value.code == 2


def test_the_library_logs_and_prints_nothing_itself(tmp_path, capsys, caplog):
    from qpformation.experiment import compare, parse_experiment

    with caplog.at_level(logging.DEBUG, logger="qpformation"):
        compare(parse_experiment(LONG_LABELS), tmp_path / "out", jobs=1, progress=False,
                figures=False, report=False)
    said = [r.getMessage() for r in caplog.records if r.name.startswith("qpformation")]
    assert said[0] == f"wide: 7 runs to run, 0 already in {tmp_path / 'out'}"
    assert sum(": run " in m for m in said) == 7             # -vv: each run
    assert said[-1].startswith("wide: 7 runs in ")
    assert capsys.readouterr() == ("", "")
