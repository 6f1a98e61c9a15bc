"""``qpformation compare``: the paper's experiment end to end, and malformed files."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pandas as pd
import pytest

import qpformation as qf
from qpformation.analysis import metrics
from qpformation.cli import main
from qpformation.controllers import controller_names
from qpformation.experiment import SHIPPED_DIR, TIMING_COLUMNS, load_experiment, read_runs

ROOT = Path(__file__).resolve().parents[2]
PAPER = SHIPPED_DIR / "paper.toml"


def _registered(name: str) -> bool:
    return name.partition(":")[0] in controller_names()


def _short_paper(tmp_path: Path, duration: float = 25.0) -> tuple[Path, list[str]]:
    """paper.toml with a shorter duration (the stop at 15-22 s stays inside it).

    Controllers whose kind is not registered yet are left out (and listed).
    """
    text = PAPER.read_text()
    text = re.sub(r"(?m)^duration = 45\.0$", f"duration = {duration}", text, count=1)
    head, *blocks = text.split("[[controllers]]")
    kept, dropped = [], []
    for b in blocks:
        name = re.search(r'name = "([^"]+)"', b)
        assert name is not None
        (kept if _registered(name.group(1)) else dropped).append(b)
    p = tmp_path / "paper_short.toml"
    p.write_text(head + "".join("[[controllers]]" + b for b in kept))
    return p, dropped


def test_every_paper_controller_is_registered() -> None:
    missing = [n for n in ("qp-exact", "qp-osqp", "qp-cvxpy", "qp-qpsolvers:daqp")
               if not _registered(n)]
    assert not missing, f"controllers of paper.toml not registered: {missing}"
    ex = load_experiment(PAPER)
    assert [c.name for c in ex.controllers][:5] == [
        "closed-form", "qp-exact", "qp-osqp", "qp-cvxpy", "qp-qpsolvers:daqp"]
    assert [c.label for c in ex.controllers][5:] == ["qp-exact+estimate", "qp-exact:sampled",
                                                     "qp-central:paper", "qp-central:sampled"]


def test_compare_paper_writes_every_file_and_agrees_with_metrics(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    exp, dropped = _short_paper(tmp_path)
    out = tmp_path / "paper"
    code = main(["compare", str(exp), "--out", str(out), "--jobs", "2", "--no-progress"])
    assert code == 0
    printed = capsys.readouterr().out
    ex = load_experiment(exp)
    labels = [c.label for c in ex.controllers]
    assert "closed-form" in labels
    # the comparison table: one column per controller, one line per headline metric
    headers = [line.split()[1:] for line in printed.splitlines() if line.startswith("metric")]
    assert [c for h in headers for c in h] == labels      # in blocks of at most 100 columns
    for m in ("max_g", "lead_time_to_goal", "chattering_rate", "control_time_max"):
        assert re.search(rf"(?m)^{m}\s", printed), m
    expected = ["runs.csv", "summary.csv", "summary.md", "report.html", "fig7_y.png",
                "constraints.png", "modes.png", "experiment.json", "experiment.toml"]
    expected += [f"fig6_snapshots_{re.sub(r'[^A-Za-z0-9_.+-]', '_', c)}.png" for c in labels]
    for name in expected:
        path = out / name
        assert path.is_file() and path.stat().st_size > 100, name
        assert f"wrote {path}" in printed or name.startswith("experiment."), name
    runs = read_runs(out)
    assert list(runs["controller"]) == labels
    assert (runs["status"] == "ok").all(), runs["error"].tolist()
    # runs.csv agrees with qf.metrics on the same runs simulated again
    for _, row in runs.iterrows():
        spec = ex.controller(row["controller"])
        res = qf.simulate(ex.scenario(0), spec.make(), seed=int(row["seed"]))
        want = metrics.summary(res)
        for k, v in want.items():
            if k in TIMING_COLUMNS:
                continue
            got = float(row[k])
            assert got == float(v) or (math.isnan(got) and math.isnan(float(v))), \
                (row["controller"], k, got, v)
        # the stored trajectories are the run's
        stored = qf.SimResult.load(next((out / "runs").glob(f"00000-*-{row['controller']}"
                                                            .replace(":", "_") + ".npz")))
        assert (stored.positions == res.positions).all()
    summ = pd.read_csv(out / "summary.csv")
    assert set(summ["controller"]) == set(labels)
    md = (out / "summary.md").read_text()
    for c in labels:
        assert f"**{c}**" in md
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 3 + len(labels)
    assert len(labels) + len(dropped) == len(load_experiment(PAPER).controllers)
    # the main job again: up to date, nothing run, nothing lost or rewritten
    before = {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}
    assert main(["compare", str(exp), "--out", str(out), "--no-progress"]) == 0
    assert "up to date" in capsys.readouterr().out
    assert {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()} == before


def _bad(tmp_path: Path, text: str | bytes) -> Path:
    p = tmp_path / "bad.toml"
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text)
    return p


GOOD = PAPER.read_text().split("[[controllers]]")[0] + '[[controllers]]\nname = "closed-form"\n'


def _run_bad(tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str | bytes
             ) -> tuple[Path, str]:
    p = _bad(tmp_path, text)
    code = main(["compare", str(p), "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith(f"qpformation: error: {p}: "), lines[0]
    assert not (tmp_path / "out").exists()
    return p, lines[0]


def test_missing_key(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = GOOD.replace("[[scenario.faults]]\ntype = \"stop\"\nrobot = \"R3\"",
                        "[[scenario.faults]]\ntype = \"stop\"")
    p, line = _run_bad(tmp_path, capsys, text)
    assert line == f"qpformation: error: {p}: scenario.faults[0].robot: missing key"


def test_wrong_type(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p, line = _run_bad(tmp_path, capsys, GOOD.replace("dt = 0.05", 'dt = "0.05"'))
    assert line == f"qpformation: error: {p}: scenario.dt: expected a number, got string '0.05'"


def test_unknown_controller(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p, line = _run_bad(tmp_path, capsys, GOOD.replace('name = "closed-form"',
                                                      'name = "potential-field"'))
    assert line.startswith(f"qpformation: error: {p}: controllers[0].name: unknown controller "
                           "'potential-field'; known: [")


def test_unknown_backend(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _registered("qp-qpsolvers")
    p, line = _run_bad(tmp_path, capsys, GOOD.replace('name = "closed-form"',
                                                      'name = "qp-qpsolvers:nosuchsolver"'))
    assert line.startswith(f"qpformation: error: {p}: controllers[0].name: ")
    assert "nosuchsolver" in line


def test_unknown_backend_argument_of_closed_form(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    p, line = _run_bad(tmp_path, capsys, GOOD.replace('name = "closed-form"',
                                                      'name = "closed-form:osqp"'))
    assert line == (f"qpformation: error: {p}: controllers[0].name: controller 'closed-form' "
                    "takes no ':osqp' argument")


def test_unknown_robot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p, line = _run_bad(tmp_path, capsys, GOOD.replace('robot = "R3"', 'robot = "R7"'))
    assert line == (f"qpformation: error: {p}: scenario.faults[0].robot: unknown robot 'R7'; "
                    "robots are ['R1', 'R2', 'R3']")


def test_unknown_robot_model(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p, line = _run_bad(tmp_path, capsys, GOOD.replace('type = "single-integrator"',
                                                      'type = "hovercraft"'))
    assert line.startswith(f"qpformation: error: {p}: scenario.robot.type: unknown robot model "
                           "'hovercraft'; known: [")


def test_negative_duration(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p, line = _run_bad(tmp_path, capsys, GOOD.replace("duration = 45.0", "duration = -1"))
    assert line == f"qpformation: error: {p}: scenario.duration: must be > 0, got -1"


def test_not_toml(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p, line = _run_bad(tmp_path, capsys, "<html><body>not an experiment</body></html>\n")
    assert line.startswith(f"qpformation: error: {p}: not a TOML file (")


def test_missing_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["compare", str(tmp_path / "absent.toml"), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 2 and "absent.toml: cannot read the experiment file" in err
    assert len(err.strip().splitlines()) == 1


def test_run_command_reports_malformed_files_the_same_way(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = _bad(tmp_path, GOOD.replace("duration = 45.0", "duration = -1"))
    assert main(["run", str(p), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"qpformation: error: {p}: scenario.duration: must be > 0, got -1"
