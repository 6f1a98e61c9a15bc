import pytest

from qpformation import bench, cli


def test_run_paper_prints_the_summary_and_writes_the_figures(tmp_path, capsys):
    assert cli.main(["run", "paper", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "max_distance" in out and "lead_goal_distance" in out
    for name in ("fig7_y.png", "fig6_snapshots.png", "modes.png", "paper.npz"):
        assert (tmp_path / name).stat().st_size > 1000


def test_unknown_controller_is_a_one_line_error_with_status_2(tmp_path, capsys):
    assert cli.main(["run", "paper", "--out", str(tmp_path), "--controller", "nope"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("qpformation: error:") and "nope" in err and "\n" not in err


def test_bench_rows_report_positive_times_for_each_size():
    rows = bench.closed_form_rows([10, 40], repeats=3)
    assert [r["robots"] for r in rows] == [10, 40]
    for r in rows:
        assert r["step [µs]"] > 0 and r["sim step [µs]"] > 0
        assert r["per robot [µs]"] == pytest.approx(r["step [µs]"] / r["robots"])
