"""What the command line prints fits a terminal: lines of at most 100 characters, and
``run`` a summary of at most 25 lines."""

from __future__ import annotations

import re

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
