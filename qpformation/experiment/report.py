"""``report.html``: one self-contained page of a comparison (figures embedded as PNG).

The page has no external resource (no script, no style sheet, no image link): the
figures are ``data:image/png;base64`` URIs, so the file can be mailed or archived
alone and opened in any browser. Wide tables scroll inside their own box; the page
itself never scrolls sideways.
"""

from __future__ import annotations

import base64
import html
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from .._io import atomic_write
from .provenance import provenance
from .spec import ExperimentSpec
from .summary import METRICS, describe, format_value, headlines, metric_label, scope

__all__ = ["render_report", "write_report"]

_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 72rem; margin: 2rem auto;
       padding: 0 1rem; color: #222; }
.scroll { overflow-x: auto; max-width: 100%; margin: 1rem 0; }
table { border-collapse: collapse; font-size: 0.85rem; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.5rem; text-align: right;
         white-space: nowrap; }
th:first-child, td:first-child { text-align: left; }
td.text, th.text { text-align: left; white-space: normal; min-width: 12rem; }
thead th { background: #f3f3f3; position: sticky; top: 0; }
figure { margin: 1.5rem 0; } figure img { max-width: 100%; height: auto; }
figcaption { font-size: 0.9rem; color: #555; }
pre, code { font-size: 0.8rem; }
pre { background: #f7f7f7; padding: 0.75rem; overflow-x: auto; }
footer { margin-top: 3rem; font-size: 0.8rem; color: #555; border-top: 1px solid #ddd; }
.bad { color: #b00; }
"""


def _cell(x: Any) -> str:
    if isinstance(x, _Text):
        return f"<td class='text'>{html.escape(x)}</td>"
    return f"<td>{html.escape(format_value(x))}</td>"


class _Text(str):
    """A cell of prose (left-aligned, wrapped)."""


def _table(header: Sequence[str], rows: Any) -> str:
    rows = [list(r) for r in rows]
    prose = {j for r in rows[:1] for j, c in enumerate(r) if isinstance(c, _Text)}
    head = "".join(f"<th class='text'>{html.escape(h)}</th>" if j in prose else
                   f"<th>{html.escape(h)}</th>" for j, h in enumerate(header))
    body = "".join("<tr>" + "".join(_cell(c) for c in r) + "</tr>" for r in rows)
    return f"<div class='scroll'><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody>" \
           "</table></div>"


def _image(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(Path(path).name)}" src="data:image/png;base64,{data}">'


def _metric_rows(summary: pd.DataFrame, controllers: Sequence[str], single: bool
                 ) -> list[list[Any]]:
    rows = []
    for m in dict.fromkeys(summary["metric"]):
        cells: list[Any] = [metric_label(m)]
        for c in controllers:
            r = summary[(summary["controller"] == c) & (summary["metric"] == m)]
            if r.empty:
                cells.append("–")
                continue
            r0 = r.iloc[0]
            if single or int(r0["runs"]) <= 1:
                cells.append(float(r0["worst"]))
            else:
                cells.append(" / ".join(format_value(float(r0[k]))
                                        for k in ("mean", "median", "worst")))
        cells.append(_Text(METRICS[m].description if m in METRICS else ""))
        rows.append(cells)
    return rows


def _provenance_html(prov: Mapping[str, Any]) -> str:
    pkgs = ", ".join(f"{k} {v}" for k, v in prov.get("packages", {}).items() if v)
    parts = [f"qpformation {prov.get('qpformation')}",
             f"Python {prov.get('python')} ({prov.get('implementation')})",
             f"{prov.get('platform')}", pkgs]
    if prov.get("git_commit"):
        parts.append(f"git commit {prov['git_commit']}")
    if prov.get("source_sha256"):
        parts.append(f"source sha256 {prov['source_sha256'][:16]}")
    command = " ".join(prov.get("command", []))
    return ("<footer><p>Made by " + html.escape("; ".join(p for p in parts if p)) + ".</p>"
            + (f"<p>Command: <code>{html.escape(command)}</code></p>" if command else "")
            + "</footer>")


def render_report(experiment: ExperimentSpec, runs: pd.DataFrame, summary: pd.DataFrame,
                  controllers: Sequence[str], figures: Sequence[tuple[str, Path]] = (),
                  worst: Mapping[str, pd.DataFrame] | None = None,
                  commands: Mapping[str, Sequence[str]] | None = None,
                  prov: Mapping[str, Any] | None = None) -> str:
    """The HTML text of the report.

    Parameters
    ----------
    experiment : ExperimentSpec
    runs : DataFrame
        ``runs.csv``.
    summary : DataFrame
        ``summary.csv`` (long format: controller, metric, runs, mean, median, worst).
    controllers : sequence of str
        Controller labels in order.
    figures : sequence of (caption, path)
        PNG files to embed.
    worst : mapping of str to DataFrame, optional
        A sweep's worst runs per controller
        (:func:`~qpformation.experiment.summary.worst_runs`).
    commands : mapping of str to list of str, optional
        The command that replays each of those runs, in the same order.
    prov : mapping, optional
        Provenance (default: :func:`~qpformation.experiment.provenance.provenance`).
    """
    prov = provenance() if prov is None else prov
    single = not experiment.is_sweep
    title = html.escape(f"qpformation — {experiment.name}")
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<meta name='viewport' content='width=device-width, initial-scale=1'>"
             f"<title>{title}</title><style>{_STYLE}</style></head><body>",
             f"<h1>{title}</h1>"]
    if experiment.description:
        parts.append(f"<p>{html.escape(experiment.description.strip())}</p>")
    parts.append(f"<p>{html.escape(scope(experiment))}</p>")
    parts.append("<h2>Safety</h2>")
    hl = headlines(runs, controllers)
    parts.append(_table(
        ["controller", "runs", "failed", "entered unsafe region", "with some g ≥ 0",
         "with some g > 0 (broken)", "worst g [m²]"],
        [[h["controller"], h["runs"], h["failed"], h["entered_unsafe"], h["violated"],
          h["broken"], h["worst_g"]] for h in hl]))
    parts.append("<h2>Metrics</h2><p>" + ("The run's value." if single else
                 "mean / median / worst over the successful runs.") + "</p>")
    parts.append(_table(["metric [unit]"] + list(controllers) + ["what it measures"],
                        _metric_rows(summary, controllers, single)))
    if worst:
        parts.append("<h2>Worst runs</h2><p>Per controller, the runs with the largest "
                     "max_g; each command replays one run alone, with its figures.</p>")
        rows = []
        for c, sub in worst.items():
            cmds = list((commands or {}).get(c, []))
            for j, (_, r) in enumerate(sub.iterrows()):
                rows.append([c, int(r["instance"]), float(r["max_g"]),
                             float(r.get("violation_time", float("nan"))),
                             _Text(cmds[j] if j < len(cmds) else "")])
        parts.append(_table(["controller", "instance", metric_label("max_g"),
                             metric_label("violation_time"), "replay"], rows))
    if figures:
        parts.append("<h2>Figures</h2>")
        for caption, path in figures:
            parts.append(f"<figure>{_image(path)}<figcaption>{html.escape(caption)}"
                         "</figcaption></figure>")
    failed = runs[runs["status"] != "ok"]
    if len(failed):
        parts.append("<h2 class='bad'>Failed runs</h2>")
        parts.append(_table(["instance", "controller", "error"],
                            [[r["instance"], r["controller"], _Text(r["error"])]
                             for _, r in failed.head(100).iterrows()]))
    if len(runs) <= 60:
        parts.append("<h2>Runs</h2>")
        cols = ["instance", "seed", "controller", "scenario", "robots", "status"]
        metric_cols = [m for m in METRICS if m in runs.columns]
        parts.append(_table(cols + [metric_label(m) for m in metric_cols],
                            runs[cols + metric_cols].itertuples(index=False, name=None)))
    else:
        parts.append(f"<p>{len(runs)} runs: see <code>runs.csv</code>.</p>")
    per = [c for c in runs.columns if "[" in c]
    if per:
        parts.append("<details><summary>Per-edge and per-robot columns of runs.csv"
                     "</summary>" + _table(["column [unit]", "what it measures"], [
                         [f"{c} [{describe(c).unit}]" if describe(c).unit else c,
                          _Text(describe(c).description)] for c in per if _known(c)])
                     + "</details>")
    parts.append("<h2>Experiment file</h2>")
    parts.append(f"<pre>{html.escape(experiment.text)}</pre>")
    parts.append(_provenance_html(prov))
    parts.append("</body></html>")
    return "\n".join(parts)


def _known(column: str) -> bool:
    try:
        describe(column)
    except KeyError:
        return False
    return True


def write_report(path: str | Path, experiment: ExperimentSpec, runs: pd.DataFrame,
                 summary: pd.DataFrame, controllers: Sequence[str],
                 figures: Sequence[tuple[str, Path]] = (),
                 worst: Mapping[str, pd.DataFrame] | None = None,
                 commands: Mapping[str, Sequence[str]] | None = None) -> Path:
    """Write :func:`render_report` to ``path`` atomically; return the path."""
    path = Path(path)
    text = render_report(experiment, runs, summary, controllers, figures, worst, commands)
    atomic_write(path, lambda fh: fh.write(text))
    return path
