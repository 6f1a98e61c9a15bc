"""``qpformation export``: a run, a run folder or a compare's worst runs; errors on one line."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from qpformation import cli
from qpformation.ros import read_run

SWEEP = """\
[experiment]
name = "tiny"
seed = 7

[scenario]
builtin = "random_tree"
duration = 3.0
dt = 0.05

[sweep]
instances = 3
robots = [3, 4]

[[controllers]]
name = "closed-form"

[[controllers]]
name = "qp-exact"
label = "qp-exact:sampled"
safety = "sampled"
"""


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "paper"
    assert cli.main(["run", "paper", "--out", str(out), "-q"]) == 0
    return out


def test_export_writes_an_mcap_and_a_bag_of_a_run_folder(run_folder, tmp_path, capsys):
    assert cli.main(["export", str(run_folder), "--to", str(tmp_path / "run.mcap")]) == 0
    assert cli.main(["export", str(run_folder / "result.npz"), "--to",
                     str(tmp_path / "run_bag"), "--storage", "sqlite3"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"wrote {tmp_path / 'run.mcap'} (result: 901 samples, ")
    assert (tmp_path / "run_bag" / "metadata.yaml").is_file()
    a, b = read_run(tmp_path / "run.mcap"), read_run(tmp_path / "run_bag")
    np.testing.assert_array_equal(a.positions, b.positions)
    assert a.controller == "closed-form"


def test_an_existing_export_is_a_one_line_error_unless_forced(run_folder, tmp_path, capsys):
    target = tmp_path / "run.mcap"
    assert cli.main(["export", str(run_folder), "--to", str(target), "-q"]) == 0
    assert cli.main(["export", str(run_folder), "--to", str(target)]) == 2
    err = capsys.readouterr().err
    assert err == f"qpformation: error: {target}: exists; not replacing it without force " \
                  "(--force)\n"
    assert cli.main(["export", str(run_folder), "--to", str(target), "--force", "-q"]) == 0


@pytest.mark.parametrize("argv, message", [
    (["--to", "x.mcap", "--worst", "2"], "--worst applies to a compare folder"),
    (["--to", "x_bag", "--format", "mcap"], "--format mcap does not match --to x_bag"),
    (["--to", "x.mcap", "--start", "nan"], "start must be a number"),
])
def test_bad_export_options_are_one_line_errors(run_folder, tmp_path, capsys, monkeypatch,
                                                argv, message):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["export", str(run_folder), *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err
    assert list(tmp_path.iterdir()) == []


def test_a_missing_result_is_a_one_line_error(tmp_path, capsys):
    assert cli.main(["export", str(tmp_path / "nope.npz"), "--to", str(tmp_path / "x.mcap")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nope.npz: no such file" in err


def test_a_compare_folder_exports_each_controllers_worst_runs(tmp_path, capsys):
    spec = tmp_path / "tiny.toml"
    spec.write_text(SWEEP)
    out = tmp_path / "cmp"
    assert cli.main(["compare", str(spec), "--out", str(out), "--jobs", "1", "-q",
                     "--no-progress"]) == 0
    assert cli.main(["export", str(out), "--to", str(tmp_path / "worst"), "--worst", "2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = sorted(p.name for p in (tmp_path / "worst").iterdir())
    assert len(names) == 4 and all(n.startswith("worst_") and n.endswith(".mcap")
                                   for n in names)
    assert len(lines) == 4 and "closed-form, instance" in lines[0]
    runs = pd.read_csv(out / "runs.csv")
    closed = runs[runs["controller"] == "closed-form"].sort_values("max_g", ascending=False)
    k = int(closed.iloc[0]["instance"])
    back = read_run(tmp_path / "worst" / f"worst_closed-form_{k}.mcap")
    assert back.constraint_values.max() == pytest.approx(closed.iloc[0]["max_g"], abs=1e-9)
    assert cli.main(["export", str(out), "--to", str(tmp_path / "worst")]) == 2
    assert "exists; not replacing it without force" in capsys.readouterr().err
    assert cli.main(["export", str(out), "--to", str(tmp_path / "bags"), "--format",
                     "rosbag2", "-q"]) == 0
    assert all((p / "metadata.yaml").is_file() for p in (tmp_path / "bags").iterdir())
