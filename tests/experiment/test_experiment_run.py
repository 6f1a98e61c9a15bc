"""Running experiments: rows, failed runs, summaries, parallel and Dask identity, resume."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from support import non_timing

import qpformation as qf
from qpformation.analysis import metrics
from qpformation.cli import main
from qpformation.controllers import ClosedFormSwitching, register_controller
from qpformation.experiment import Experiment, parse_experiment, planning, single, summary
from qpformation.experiment import comparison as runner

SWEEP = """
[experiment]
name = "small-sweep"
seed = 3

[scenario]
builtin = "random_tree"
duration = 4.0
dt = 0.05
goal_distance = 1.5

[sweep]
instances = 4
robots = [4, 8]
perturb = 0.05

[sweep.faults]
count = 1
start = [0.5, 2.0]
duration = [0.5, 1.5]

[[controllers]]
name = "closed-form"

[[controllers]]
name = "closed-form"
label = "cf-minimal"
alpha = "minimal"
"""


def _write(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@dataclass
class _FailingController(ClosedFormSwitching):
    """The closed-form law that reports an infeasible QP once t >= fail_at."""

    fail_at: float = 1.0
    name: str = "test-fail"

    def compute(self, network: qf.model.Network, views: qf.controllers.Views,
                nominal: Any = None) -> qf.controllers.ControlOutput:
        if views.t >= self.fail_at:
            raise qf.InfeasibleQP(f"robot 'R1': infeasible at t = {views.t:.2f}", robot="R1")
        return super().compute(network, views)


register_controller("test-fail", lambda arg, params: _FailingController(**params))


def test_plan_and_run_ids() -> None:
    ex = parse_experiment(SWEEP)
    runs = runner.plan(ex)
    assert len(runs) == 8
    assert [(r.instance, r.controller) for r in runs[:3]] == [
        (0, "closed-form"), (0, "cf-minimal"), (1, "closed-form")]
    ids = [r.run_id for r in runs]
    assert len(set(ids)) == 8
    assert runner.Run(3, "qp-qpsolvers:daqp", 4).run_id == "00003-04-qp-qpsolvers_daqp"


def test_run_one_row_is_the_metrics_summary_of_the_run() -> None:
    ex = parse_experiment(SWEEP)
    row, res = runner.run_one(ex, 2, "cf-minimal", keep_result=True)
    assert res is not None
    scen = ex.scenario(2)
    again = qf.simulate(scen, ClosedFormSwitching(alpha="minimal"), seed=ex.seed_of(2))
    want = metrics.summary(again)
    for k, v in want.items():
        if k in summary.TIMING_COLUMNS:
            continue
        assert row[k] == v or (math.isnan(v) and math.isnan(row[k])), k
    assert row["status"] == "ok" and row["error"] == ""
    assert (row["instance"], row["seed"], row["controller"]) == (2, ex.seed_of(2), "cf-minimal")
    assert row["robots"] == scen.network.n and row["scenario"] == scen.name
    np.testing.assert_array_equal(res.positions, again.positions)


def test_failed_runs_are_rows_not_crashes(tmp_path: Path) -> None:
    text = SWEEP.split("[[controllers]]")[0] + (
        '[[controllers]]\nname = "closed-form"\n'
        '[[controllers]]\nname = "test-fail"\nfail_at = 1.0\n')
    ex = parse_experiment(text)
    assert [c.label for c in ex.controllers] == ["closed-form", "test-fail"]
    res = runner.compare(ex, tmp_path / "out", jobs=1, progress=False, figures=False)
    runs = res.runs
    bad = runs[runs["controller"] == "test-fail"]
    assert len(bad) == 4 and (bad["status"] == "error").all()
    assert bad["error"].str.startswith("InfeasibleQP: robot 'R1': infeasible at t = 1.00").all()
    assert bad["max_g"].isna().all()
    good = runs[runs["controller"] == "closed-form"]
    assert (good["status"] == "ok").all() and good["max_g"].notna().all()
    hl = {h["controller"]: h for h in summary.headlines(runs, ["closed-form", "test-fail"])}
    assert hl["test-fail"]["failed"] == 4 and hl["closed-form"]["failed"] == 0
    md = (tmp_path / "out" / "summary.md").read_text()
    assert "## Failed runs" in md and "4 runs failed" in md
    on_disk = runner.read_runs(tmp_path / "out")
    assert list(on_disk["status"]) == list(runs["status"])


def test_summary_statistics_match_the_rows(tmp_path: Path) -> None:
    ex = parse_experiment(SWEEP)
    res = runner.compare(ex, tmp_path / "out", jobs=1, progress=False, figures=False,
                         report=False)
    runs = runner.read_runs(tmp_path / "out")
    summ = pd.read_csv(tmp_path / "out" / "summary.csv")
    for c in ("closed-form", "cf-minimal"):
        sub = runs[runs["controller"] == c]
        for m in ("max_g", "mode_switches", "path_length", "final_formation_error"):
            r = summ[(summ["controller"] == c) & (summ["metric"] == m)].iloc[0]
            vals = sub[m].to_numpy(dtype=float)
            assert r["runs"] == 4
            assert r["mean"] == pytest.approx(vals.mean(), rel=1e-12)
            assert r["median"] == pytest.approx(np.median(vals), rel=1e-12)
            assert r["worst"] == vals.max()
    # per-edge and per-robot columns: the union over the instances, empty where absent
    per = [c for c in runs.columns if "[" in c]
    assert per and runs[per].isna().any().any()
    assert not any("[" in m for m in summ["metric"])
    md = (tmp_path / "out" / "summary.md").read_text()
    for h in summary.headlines(res.runs, ["closed-form", "cf-minimal"]):
        assert (f"**{h['controller']}**: {h['entered_unsafe']} of 4 runs entered the unsafe "
                "region") in md
        assert f"max g = {h['worst_g']:.4g} m²" in md


def test_lead_that_never_arrives_is_worst_inf() -> None:
    runs = pd.DataFrame({"controller": ["a", "a", "a"], "status": ["ok"] * 3,
                         "lead_time_to_goal": [10.0, float("nan"), 20.0],
                         "max_g": [-1.0, -0.5, -2.0]})
    s = summary.summarise(runs, ["a"])
    t = s[s["metric"] == "lead_time_to_goal"].iloc[0]
    assert t["mean"] == 15.0 and t["median"] == 15.0 and math.isinf(t["worst"])
    assert t["runs"] == 2
    g = s[s["metric"] == "max_g"].iloc[0]
    assert g["worst"] == -0.5 and g["mean"] == pytest.approx(-7 / 6)


def test_serial_local_parallel_and_dask_rows_are_identical(tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    ex = parse_experiment(SWEEP)
    serial = runner.compare(ex, tmp_path / "serial", jobs=1, progress=False, figures=False,
                            report=False)
    par = runner.compare(ex, tmp_path / "par", jobs=2, progress=False, figures=False,
                         report=False)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        dask = runner.compare(ex, tmp_path / "dask", scheduler=cluster.scheduler_address,
                              progress=False, figures=False, report=False)
    assert serial.ran == par.ran == dask.ran == 8
    a, b, c = (non_timing(runner.read_runs(tmp_path / d)) for d in ("serial", "par", "dask"))
    pd.testing.assert_frame_equal(a, b)
    pd.testing.assert_frame_equal(a, c)
    assert set(summary.TIMING_COLUMNS) <= set(runner.read_runs(tmp_path / "par").columns)


def test_resume_after_an_injected_crash_reruns_nothing_twice(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    ex = parse_experiment(SWEEP)
    out = tmp_path / "out"
    real = runner.write_run
    written: list[str] = []

    def crash_after_three(*args: Any, **kw: Any) -> None:
        if len(written) == 3:
            raise KeyboardInterrupt
        real(*args, **kw)
        written.append(args[1].run_id)

    monkeypatch.setattr(runner, "write_run", crash_after_three)
    with pytest.raises(KeyboardInterrupt):
        runner.compare(ex, out, jobs=1, progress=False, figures=False, report=False)
    monkeypatch.setattr(runner, "write_run", real)
    assert sorted(p.stem for p in (out / "runs").glob("*.json")) == sorted(written)
    assert not (out / "runs.csv").exists()
    res = runner.compare(ex, out, jobs=1, resume=True, progress=False, figures=False,
                         report=False)
    assert (res.ran, res.skipped) == (5, 3)
    keys = list(zip(res.runs["instance"], res.runs["controller"]))
    assert len(keys) == len(set(keys)) == 8
    fresh = runner.compare(ex, tmp_path / "fresh", jobs=1, progress=False, figures=False,
                           report=False)
    pd.testing.assert_frame_equal(non_timing(runner.read_runs(out)),
                                  non_timing(runner.read_runs(fresh.out)))


def test_resume_refuses_another_experiment(tmp_path: Path) -> None:
    ex = parse_experiment(SWEEP)
    out = tmp_path / "out"
    runner.compare(ex, out, jobs=1, progress=False, figures=False, report=False)
    other = parse_experiment(SWEEP.replace("seed = 3", "seed = 4"))
    with pytest.raises(qf.errors.OutputFolderError, match="another experiment definition"):
        runner.compare(other, out, jobs=1, resume=True, progress=False)
    # without --resume it is refused too; --force moves the old runs aside
    with pytest.raises(qf.errors.OutputFolderError, match="another experiment definition"):
        runner.compare(other, out, jobs=1, progress=False)
    res = runner.compare(other, out, jobs=1, force=True, progress=False, figures=False,
                         report=False)
    assert (res.ran, res.skipped) == (8, 0) and res.moved_to == tmp_path / "out.old-1"


def test_run_command_reruns_one_run_alone(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                          ) -> None:
    exp = _write(tmp_path, SWEEP)
    res = runner.compare(exp, tmp_path / "all", jobs=1, progress=False, figures=False,
                         report=False)
    out = tmp_path / "one"
    code = main(["run", str(exp), "--controller", "cf-minimal", "--instance", "2",
                 "--out", str(out)])
    assert code == 0
    printed = capsys.readouterr().out
    assert "instance 2" in printed and "max_g" in printed
    row = json.loads((out / "run.json").read_text())
    want = res.runs[(res.runs["instance"] == 2) & (res.runs["controller"] == "cf-minimal")]
    want_row = want.iloc[0].to_dict()
    for k, v in row.items():
        if k in summary.TIMING_COLUMNS:
            continue
        w = want_row[k]
        assert v == w or (isinstance(v, float) and math.isnan(v) and math.isnan(w)), k
    loaded = qf.SimResult.load(out / "result.npz")
    assert loaded.meta["seed"] == row["seed"]
    for name in ("fig7_y.png", "fig6_snapshots.png", "modes.png", "constraints.png"):
        assert (out / name).stat().st_size > 1000


def test_run_command_rejects_unknown_controller_and_instance(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    exp = _write(tmp_path, SWEEP)
    assert main(["run", str(exp), "--controller", "pid", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "--controller 'pid' is not in the experiment" in err and str(exp) in err
    assert main(["run", str(exp), "--instance", "9", "--out", str(tmp_path / "o")]) == 2
    assert "instance must be an integer in [0, 3], got 9" in capsys.readouterr().err


def test_sweep_figures_and_report(tmp_path: Path) -> None:
    ex = parse_experiment(SWEEP)
    res = runner.compare(ex, tmp_path / "out", jobs=1, progress=False)
    names = {p.name for p in res.files}
    assert {"runs.csv", "summary.csv", "summary.md", "distributions.png",
            "report.html"} <= names
    assert {"worst_closed-form.png", "worst_cf-minimal.png"} <= names
    html = (tmp_path / "out" / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 1 + 2  # distributions, a worst run each
    assert "<h2>Worst runs</h2>" in html
    assert "--controller cf-minimal --instance" in html
    assert "<script" not in html and "<link" not in html and 'src="http' not in html
    assert "entered unsafe region" in html


def test_bad_jobs(tmp_path: Path) -> None:
    ex: Experiment = parse_experiment(SWEEP)
    with pytest.raises(qf.InvalidInputError, match="jobs must be a positive integer, got 0"):
        runner.compare(ex, tmp_path, jobs=0)


def test_an_instance_that_cannot_be_built_fails_before_any_run(tmp_path: Path) -> None:
    for seed in range(100):  # an experiment whose instance 0 is not its smallest team
        base = parse_experiment(SWEEP.replace("seed = 3", f"seed = {seed}"))
        sizes = [base.scenario(k).network.n for k in range(base.instances)]
        if sizes[0] > min(sizes):
            break
    name = f"R{sizes[0] - 1}"
    text = SWEEP.replace("seed = 3", f"seed = {seed}").replace(
        "count = 1\n", f'count = 1\nrobots = ["{name}"]\n')
    ex = parse_experiment(text, source="s.toml")  # instance 0 has that robot
    with pytest.raises(qf.errors.ExperimentError,
                       match="s.toml: sweep.faults.robots: unknown robot "
                                                 f"'{name}'"):
        runner.compare(ex, tmp_path / "out", jobs=1, progress=False)
    assert not (tmp_path / "out").exists()


def test_an_instance_outside_the_preflight_sample_that_cannot_be_built_is_a_failed_row(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(planning, "PREFLIGHT_SAMPLE", 2)   # instance 0 and one drawn at random
    text = SWEEP.replace("instances = 4", "instances = 12").replace(
        "count = 1\n", 'count = 1\nrobots = ["R7"]\n')       # only teams of 8 have R7
    for seed in range(300):
        try:
            ex = parse_experiment(text.replace("seed = 3", f"seed = {seed}"), source="s.toml")
            runner.preflight(ex)
        except qf.errors.ExperimentError:
            continue
        break
    else:
        pytest.fail("no seed whose sample builds")
    res = runner.compare(ex, tmp_path / "out", jobs=1, progress=False, figures=False,
                         report=False)
    runs = res.runs
    failed = runs[runs["status"] == "error"]
    assert len(runs) == 24 and 0 < len(failed) < 24
    assert failed["error"].str.contains("s.toml: sweep.faults.robots: unknown robot 'R7'").all()
    assert failed["robots"].isna().all() and (failed["scenario"] == "").all()
    assert (runs.loc[runs["status"] == "ok", "robots"] == 8).all()
    on_disk = runner.read_runs(tmp_path / "out")
    assert (on_disk["status"] == "error").sum() == len(failed)
    # run alone, such an instance is bad input: one line, exit 2, nothing written
    bad = int(failed["instance"].iloc[0])
    exp = _write(tmp_path, ex.text)
    with pytest.raises(qf.errors.ExperimentError, match="unknown robot 'R7'"):
        single.run_single(ex, "closed-form", bad, tmp_path / "one")
    assert main(["run", str(exp), "--instance", str(bad), "--out", str(tmp_path / "one")]) == 2
    assert not (tmp_path / "one").exists()


def test_out_that_is_a_file(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(qf.InvalidInputError, match="--out .*file: cannot write there"):
        runner.compare(parse_experiment(SWEEP), tmp_path / "file", jobs=1, progress=False)


def test_atomic_write_gives_ordinary_permissions(tmp_path) -> None:
    import stat

    from qpformation._io import atomic_write

    umask = os.umask(0o022)
    os.umask(umask)
    p = tmp_path / "report.html"
    atomic_write(p, lambda fh: fh.write("<html></html>"))
    assert p.read_text() == "<html></html>"
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask
    assert [q.name for q in tmp_path.iterdir()] == ["report.html"]
