"""A controller on the first N instances of a sweep: plan, run files, resume, tables."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
from support import non_timing

from qpformation.cli import main
from qpformation.experiment import comparison as runner
from qpformation.experiment import load_experiment, parse_experiment, shipped_experiments, summary
from qpformation.experiment.tables import world_table

SWEEP = """
[experiment]
name = "first-two"
seed = 5

[scenario]
builtin = "random_tree"
duration = 3.0
dt = 0.05
goal_distance = 1.5

[sweep]
instances = 4
robots = [4, 7]
perturb = 0.05

[sweep.faults]
count = 1
start = [0.5, 1.5]
duration = [0.5, 1.0]

[[controllers]]
name = "closed-form"

[[controllers]]
name = "closed-form"
label = "cf-minimal"
alpha = "minimal"
instances = 2

[[controllers]]
name = "qp-exact"
"""

#: (instance, controller) of every run the experiment asks for, in plan order.
EXPECTED = [(0, "closed-form"), (0, "cf-minimal"), (0, "qp-exact"),
            (1, "closed-form"), (1, "cf-minimal"), (1, "qp-exact"),
            (2, "closed-form"), (2, "qp-exact"),
            (3, "closed-form"), (3, "qp-exact")]


def _compare(ex: Any, out: Path, **kw: Any) -> runner.CompareResult:
    kw = {"jobs": 1, "progress": False, "figures": False, "report": False, **kw}
    return runner.compare(ex, out, **kw)


def test_plan_has_the_limited_controller_on_its_first_instances_only() -> None:
    ex = parse_experiment(SWEEP)
    assert [(r.instance, r.controller) for r in runner.plan(ex)] == EXPECTED
    assert ex.runs == len(EXPECTED) == 10
    assert [r.index for r in runner.plan(ex) if r.controller == "cf-minimal"] == [1, 1]


@pytest.mark.parametrize("jobs", [1, 2])
def test_compare_runs_exactly_the_planned_runs(tmp_path: Path, jobs: int) -> None:
    ex = parse_experiment(SWEEP)
    out = tmp_path / "out"
    res = _compare(ex, out, jobs=jobs, figures=True, report=True)
    assert (res.ran, res.skipped) == (10, 0)
    assert list(zip(res.runs["instance"], res.runs["controller"])) == EXPECTED
    on_disk = runner.read_runs(out)
    assert list(zip(on_disk["instance"], on_disk["controller"])) == EXPECTED
    assert (on_disk["status"] == "ok").all()
    files = sorted(p.stem for p in (out / "runs").glob("*.json"))
    assert files == sorted(runner.Run(k, c, j).run_id for k, c, j in
                           [(k, c, ["closed-form", "cf-minimal", "qp-exact"].index(c))
                            for k, c in EXPECTED])
    meta = json.loads((out / "experiment.json").read_text())
    assert meta["runs"] == 10 and meta["complete"] is True and meta["instances"] == 4


def test_the_limited_runs_are_those_of_the_unlimited_experiment(tmp_path: Path) -> None:
    limited = _compare(parse_experiment(SWEEP), tmp_path / "a").runs
    full = _compare(parse_experiment(SWEEP.replace("instances = 2\n", "")), tmp_path / "b").runs
    assert len(full) == 12
    keep = ~((full["controller"] == "cf-minimal") & (full["instance"] >= 2))
    pd.testing.assert_frame_equal(non_timing(limited).reset_index(drop=True),
                                  non_timing(full[keep]).reset_index(drop=True))


def test_resume_after_it_runs_nothing_and_finds_nothing_missing(tmp_path: Path) -> None:
    ex = parse_experiment(SWEEP)
    out = tmp_path / "out"
    _compare(ex, out)
    again = _compare(ex, out, resume=True)
    assert (again.ran, again.skipped) == (0, 10)
    state = runner.inspect_folder(out)
    assert state.complete and len(state.run_ids) == 10
    up = _compare(ex, out)                              # without --resume: up to date
    assert up.up_to_date and (up.ran, up.skipped) == (0, 10)


def test_resume_after_a_crash_runs_only_the_missing_planned_runs(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ex = parse_experiment(SWEEP)
    out = tmp_path / "out"
    real = runner.write_run
    written: list[str] = []

    def crash_after_four(*args: Any, **kw: Any) -> None:
        if len(written) == 4:
            raise KeyboardInterrupt
        real(*args, **kw)
        written.append(args[1].run_id)

    monkeypatch.setattr(runner, "write_run", crash_after_four)
    with pytest.raises(runner.Interrupted) as info:
        _compare(ex, out)
    assert (info.value.saved, info.value.total) == (4, 10)
    monkeypatch.setattr(runner, "write_run", real)
    with pytest.raises(Exception, match="holds 4 of 10 runs") as refused:
        _compare(ex, out)
    assert "--resume runs the other 6" in str(refused.value)
    res = _compare(ex, out, resume=True)
    assert (res.ran, res.skipped) == (6, 4)
    assert list(zip(res.runs["instance"], res.runs["controller"])) == EXPECTED


def test_tables_and_report_count_each_controllers_runs(tmp_path: Path) -> None:
    ex = parse_experiment(SWEEP)
    out = tmp_path / "out"
    res = _compare(ex, out, report=True)
    labels = ["closed-form", "cf-minimal", "qp-exact"]
    hl = {h["controller"]: h["runs"] for h in summary.headlines(res.runs, labels)}
    assert hl == {"closed-form": 4, "cf-minimal": 2, "qp-exact": 4}
    summ = pd.read_csv(out / "summary.csv")
    for label, n in hl.items():
        assert (summ[(summ["controller"] == label) & (summ["metric"] == "max_g")]["runs"]
                == n).all()
    sentence = ("4 scenario instances, 3 controllers, 10 runs: cf-minimal on the first 2; "
                "the other 2 on all 4 (experiment seed 5).")
    assert summary.scope(ex) == sentence
    md = (out / "summary.md").read_text()
    assert sentence in md
    assert "| runs | 4 | 2 | 4 |" in md
    assert "**cf-minimal**: " in md and " of 2 runs entered the unsafe region" in md
    table = summary.comparison_table(res.runs, res.summary, labels, sweep=True)
    assert table.startswith("mean over each controller's successful runs")
    assert table.splitlines()[3].split() == ["runs", "4", "2", "4"]
    html = (out / "report.html").read_text()
    assert sentence in html
    assert "<tr><td>cf-minimal</td><td>2</td><td>0</td>" in html


def test_scope_without_limits_is_the_product() -> None:
    ex = parse_experiment(SWEEP.replace("instances = 2\n", ""))
    assert summary.scope(ex) == ("4 scenario instances × 3 controllers = 12 runs "
                                 "(experiment seed 5).")
    assert summary.scope(ex, seed=False) == "4 scenario instances × 3 controllers = 12 runs"


def test_list_gives_each_sweeps_runs(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["list"]) == 0
    printed = capsys.readouterr().out
    for name in shipped_experiments():
        ex = load_experiment(name)
        if ex.is_sweep:
            assert f"{summary.scope(ex, seed=False)}; controllers: " in printed, name


def test_cli_compare_prints_each_controllers_runs(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    exp = tmp_path / "exp.toml"
    exp.write_text(SWEEP)
    assert main(["compare", str(exp), "--out", str(tmp_path / "out"), "--jobs", "1",
                 "--no-progress"]) == 0
    printed = capsys.readouterr().out
    runs_line = next(line for line in printed.splitlines() if line.startswith("runs "))
    assert runs_line.split() == ["runs", "4", "2", "4"]


def test_forest_table_counts_runs_and_compares_on_the_shared_instances(tmp_path: Path
                                                                        ) -> None:
    # closed-form on 4 instances, "few" on the first 2: its comparison is on those 2
    ttg = {"closed-form": [10.0, 20.0, 30.0, float("nan")], "few": [12.0, float("nan")],
           "all": [11.0, 21.0, 31.0, 41.0]}
    rows = [{"instance": k, "controller": c, "status": "ok", "lead_time_to_goal": t,
             "lead_at_goal": float(t == t), "collisions": k, "obstacle_hits": 0,
             "range_violations": 0, "max_g": -1.0 + k, "min_obstacle_clearance": 0.1,
             "min_pair_distance": 0.3}
            for k in range(4) for c, ts in ttg.items() if k < len(ts) for t in [ts[k]]]
    pd.DataFrame(rows).to_csv(tmp_path / "runs.csv", index=False)
    table = world_table(tmp_path).set_index("controller")
    assert table["runs"].to_dict() == {"closed-form": 4, "few": 2, "all": 4}
    shared = table["both arrive, of the runs shared with closed-form"]
    assert shared.to_dict() == {"closed-form": "3/4", "few": "1/2", "all": "3/4"}
    assert table.loc["few", "its mean time to goal there [s]"] == 12.0
    assert table.loc["few", "closed-form's there [s]"] == 10.0
    assert table.loc["all", "its mean time to goal there [s]"] == 21.0
    assert table.loc["all", "closed-form's there [s]"] == 20.0
    assert table.loc["few", "collisions"] == "1 (1)"
    assert table.loc["few", "lead at goal"] == "1/2"
