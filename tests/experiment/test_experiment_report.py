"""The report a person reads: one value per run, every metric explained, provenance, a browser."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
from html import escape
from pathlib import Path

import numpy as np
import pytest

import qpformation as qf
from qpformation.experiment import METRICS, format_value, parse_experiment
from qpformation.experiment.comparison import compare
from qpformation.experiment.summary import describe

TEXT = """
[experiment]
name = "short"
description = "The §VI line, shortened."

[scenario]
builtin = "paper_line"
duration = 20.0

[[scenario.faults]]
type = "stop"
robot = "R3"
start = 5.0
duration = 5.0

[[controllers]]
name = "closed-form"

[[controllers]]
name = "qp-exact"
label = "qp-exact+estimate"
neighbour_motion = "estimate"
"""


@pytest.fixture(scope="module")
def done(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("report") / "out"
    compare(parse_experiment(TEXT, source="short.toml"), out, jobs=1, progress=False)
    return out


def test_a_single_run_shows_one_value_and_every_metric_is_described(done: Path) -> None:
    html = (done / "report.html").read_text()
    metrics_table = html.split("<h2>Metrics</h2>")[1].split("</table>")[0]
    assert " / " not in metrics_table  # one run: its value, not "x / x / x"
    assert "The run's value." in html
    for name, m in METRICS.items():
        if f">{name}" in metrics_table:
            assert m.description and escape(m.description) in metrics_table, name
    assert "max_g [m²]" in metrics_table and "violation_time [edge·s]" in metrics_table
    runs = qf.experiment.read_runs(done)
    for col in runs.columns[len(qf.experiment.ID_COLUMNS):]:
        assert describe(col).description, col  # every column of runs.csv is explained
    md = (done / "summary.md").read_text()
    assert "## Metrics (the run's value)" in md and " / " not in md.split("## Metrics")[1]


def test_wide_tables_scroll_in_their_own_box(done: Path) -> None:
    html = (done / "report.html").read_text()
    assert html.count("<table>") == html.count("<div class='scroll'><table>")
    assert ".scroll { overflow-x: auto;" in html


def test_provenance_in_experiment_json_and_at_the_foot(done: Path) -> None:
    meta = json.loads((done / "experiment.json").read_text())
    prov = meta["provenance"]
    assert prov["qpformation"] == qf.__version__
    assert prov["packages"]["numpy"] == np.__version__
    assert prov["packages"]["osqp"] and prov["python"] and prov["platform"]
    assert prov["command"]
    if shutil.which("git") and (Path(qf.__file__).parent.parent / ".git").exists():
        assert re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", prov["git_commit"] or "")
    foot = (done / "report.html").read_text().split("<footer>")[1]
    assert f"qpformation {qf.__version__}" in foot and f"numpy {np.__version__}" in foot
    assert "Command:" in foot


def test_figure_titles_use_the_run_label() -> None:
    res = qf.simulate(qf.scenarios.paper_line(duration=2.0), qf.ClosedFormSwitching())
    fig = qf.plot.snapshots(res, times=(0.0, 1.0), label="qp-exact+estimate")
    assert fig._suptitle.get_text() == "snapshots — qp-exact+estimate"  # type: ignore[union-attr]
    fig = qf.plot.mode_timeline(res, label="mine")
    assert fig.axes[0].get_title() == "modes — mine"


def test_format_value() -> None:
    assert format_value(3) == "3" and format_value(np.int64(1000)) == "1000"
    assert format_value(0.057469) == "0.05747" and format_value(math.nan) == "–"
    assert format_value(math.inf) == "never" and format_value(True) == "1"


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

_PROBE = """
<pre id="probe"></pre>
<script>
window.addEventListener("load", () => {
  const imgs = Array.from(document.images);
  const bad = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.alt);
  const ext = performance.getEntriesByType("resource").map(e => e.name)
      .filter(n => !n.startsWith("data:"));
  const d = document.documentElement;
  document.getElementById("probe").textContent = JSON.stringify({
    images: imgs.length, undecoded: bad, external: ext,
    scrollWidth: d.scrollWidth, clientWidth: d.clientWidth});
});
</script>
"""


SWEEP = """
[experiment]
name = "sweep"
seed = 1
[scenario]
builtin = "random_tree"
duration = 3.0
goal_distance = 1.5
[sweep]
instances = 4
robots = [8, 12]
[[controllers]]
name = "closed-form"
[[controllers]]
name = "closed-form"
label = "closed-form-with-a-long-label+minimal"
alpha = "minimal"
"""


@pytest.mark.skipif(CHROMIUM is None, reason="no headless browser: apt-get install chromium "
                                             "(Debian) to run this test")
@pytest.mark.parametrize("kind", ["single", "sweep"])
def test_the_page_in_a_headless_browser(done: Path, tmp_path: Path, kind: str) -> None:
    """Offline, every image decodes, no sideways scrolling of the page at 1280 px."""
    if kind == "sweep":  # a wide Runs table: 8 runs with per-edge columns
        done = tmp_path / "sweep"
        compare(parse_experiment(SWEEP), done, jobs=1, progress=False)
    page = tmp_path / "report.html"
    page.write_text((done / "report.html").read_text().replace("</body>", _PROBE + "</body>"))
    proc = subprocess.run(
        [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--window-size=1280,900",
         "--host-resolver-rules=MAP * ~NOTFOUND", "--virtual-time-budget=10000",
         "--dump-dom", page.as_uri()], capture_output=True, text=True, timeout=120)
    found = re.search(r'<pre id="probe">(.*?)</pre>', proc.stdout, re.S)
    assert found, proc.stderr[-2000:]
    probe = json.loads(found.group(1).replace("&quot;", '"'))
    assert probe["images"] == (3 + 2 if kind == "single" else 1 + 2)
    assert probe["undecoded"] == []
    assert probe["external"] == []
    assert probe["scrollWidth"] <= probe["clientWidth"] <= 1280, probe
