import os
import subprocess
import sys
from pathlib import Path

import pytest

import qpformation
from qpformation import cli
from qpformation.bench import laws as bench

ROOT = Path(__file__).resolve().parents[2]


def test_run_paper_prints_the_summary_and_writes_the_figures(tmp_path, capsys):
    assert cli.main(["run", "paper", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "max_distance" in out and "lead_goal_distance" in out and "closed-form" in out
    for name in ("fig7_y.png", "fig6_snapshots.png", "modes.png", "result.npz", "run.json"):
        assert (tmp_path / name).stat().st_size > 500


def test_run_by_name_from_any_folder_into_its_own_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "fig1", "--controller", "closed-form", "-q"]) == 0
    assert capsys.readouterr().out == ""
    out = tmp_path / "results" / "run-fig1-closed-form-0"
    assert (out / "run.json").is_file() and (out / "fig6_snapshots.png").is_file()


def test_unknown_controller_is_a_one_line_error_with_status_2(tmp_path, capsys):
    assert cli.main(["run", "paper", "--out", str(tmp_path), "--controller", "nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("qpformation: error:") and "nope" in err and "\n" not in err


@pytest.mark.parametrize("argv, message", [
    (["run", "paper", "--instance", "7"], "--instance does not apply: experiment 'paper' has "
                                          "one scenario instance"),
    (["run", "papr"], "unknown experiment 'papr'; did you mean 'paper'?"),
    (["compare", "paper", "--out", "x", "--jobs", "2", "--scheduler", "tcp://h:1"],
     "--jobs does not apply with --scheduler"),
])
def test_flags_and_names_that_do_not_apply_are_refused(tmp_path, monkeypatch, capsys, argv,
                                                       message):
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and message in err, err
    assert list(tmp_path.iterdir()) == []


def test_resume_and_force_exclude_each_other(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["compare", "paper", "--out", "x", "--resume", "--force"])
    assert exc.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_version_help_list_and_python_m(tmp_path, capsys):
    assert cli.main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"qpformation {qpformation.__version__}"
    with pytest.raises(SystemExit):
        cli.main(["--help"])
    text = capsys.readouterr().out
    assert "examples:" in text and "qpformation compare paper --out results/paper" in text
    assert cli.main(["list"]) == 0
    listed = capsys.readouterr().out
    for name in ("paper", "fig1", "sweep", "QP backends available here: exact"):
        assert name in listed
    assert cli.main(["list", "-q"]) == 0
    assert "paper" in capsys.readouterr().out.split()
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run([sys.executable, "-m", "qpformation", "--version"], cwd=tmp_path,
                          env=env, capture_output=True, text=True, check=True)
    assert done.stdout.strip() == f"qpformation {qpformation.__version__}"


def test_bench_rows_report_positive_times_for_each_size():
    rows = bench.closed_form_rows([10, 40], repeats=3)
    assert [r["robots"] for r in rows] == [10, 40]
    for r in rows:
        assert r["step [µs]"] > 0 and r["sim step [µs]"] > 0
        assert r["per robot [µs]"] == pytest.approx(r["step [µs]"] / r["robots"])


def test_navigation_bench_row_times_both_gradients_on_one_world():
    (row,) = bench.navigation_rows(points=200, obstacles=10, repeats=3, rounds=2)
    assert row["points"] == 200 and row["obstacles"] == 10
    assert row["quadratic per robot [ns]"] > 0 and row["navigation per robot [ns]"] > 0
    assert row["ratio"] == pytest.approx(row["navigation per robot [ns]"]
                                         / row["quadratic per robot [ns]"])
    assert row["ratio min"] <= row["ratio max"]
    nf = bench.bench_world(10)
    assert len(nf.world.obstacles) == 10


def test_run_writes_a_video_and_refuses_a_bad_one_before_running(tmp_path, monkeypatch, capsys):
    from PIL import Image

    monkeypatch.chdir(tmp_path)
    assert cli.main(["run", "paper", "--out", "one", "--video", "paper.avi"]) == 2
    assert "give a .gif or .mp4" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
    assert cli.main(["run", "paper", "--out", "one", "--video", "paper.gif", "-q"]) == 0
    with Image.open(tmp_path / "paper.gif") as im:
        assert im.n_frames > 50
