"""``report.html``: one self-contained page of a comparison (figures embedded as PNG).

The page has no external resource (no script, no style sheet, no image link): the
figures are ``data:image/png;base64`` URIs, so the file can be mailed or archived
alone and opened in any browser.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd

from ._io import atomic_write
from ._version import __version__

if TYPE_CHECKING:
    from .experiments import Experiment

__all__ = ["render_report", "write_report"]

_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 72rem; margin: 2rem auto;
       padding: 0 1rem; color: #222; }
table { border-collapse: collapse; margin: 1rem 0; font-size: 0.85rem; }
th, td { border: 1px solid #ccc; padding: 0.25rem 0.5rem; text-align: right; }
th:first-child, td:first-child { text-align: left; }
thead th { background: #f3f3f3; }
figure { margin: 1.5rem 0; } figure img { max-width: 100%; }
figcaption { font-size: 0.9rem; color: #555; }
pre { background: #f7f7f7; padding: 0.75rem; overflow-x: auto; font-size: 0.8rem; }
.bad { color: #b00; }
"""


def _fmt(x: Any) -> str:
    if isinstance(x, float):
        if math.isnan(x):
            return "–"
        if math.isinf(x):
            return "never" if x > 0 else "−inf"
        return f"{x:.4g}"
    return html.escape(str(x))


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in r) + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _image(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
    return f'<img alt="{html.escape(Path(path).name)}" src="data:image/png;base64,{data}">'


def render_report(experiment: Experiment, runs: pd.DataFrame, summary: pd.DataFrame,
                  controllers: Sequence[str], figures: Sequence[tuple[str, Path]] = ()
                  ) -> str:
    """The HTML text of the report.

    Parameters
    ----------
    experiment : Experiment
    runs : DataFrame
        ``runs.csv``.
    summary : DataFrame
        ``summary.csv`` (long format: controller, metric, runs, mean, median, worst).
    controllers : sequence of str
        Controller labels in order.
    figures : sequence of (caption, path)
        PNG files to embed.
    """
    from .runner import HEADLINE_METRICS, headlines

    title = html.escape(f"qpformation — {experiment.name}")
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
             f"<title>{title}</title><style>{_STYLE}</style></head><body>",
             f"<h1>{title}</h1>"]
    if experiment.description:
        parts.append(f"<p>{html.escape(experiment.description.strip())}</p>")
    parts.append(f"<p>{experiment.instances} scenario instance(s) × {len(controllers)} "
                 f"controller(s) = {len(runs)} runs; experiment seed {experiment.seed}; "
                 f"qpformation {__version__}.</p>")
    parts.append("<h2>Safety</h2>")
    hl = headlines(runs, controllers)
    parts.append(_table(
        ["controller", "runs", "failed", "entered unsafe region", "with some g ≥ 0",
         "worst g [m²]"],
        [[h["controller"], h["runs"], h["failed"], h["entered_unsafe"], h["violated"],
          h["worst_g"]] for h in hl]))
    parts.append("<h2>Metrics</h2><p>mean / median / worst over the successful runs.</p>")
    rows = []
    for m in dict.fromkeys(summary["metric"]):
        desc = HEADLINE_METRICS.get(m, ("", ""))[1]
        cells: list[Any] = [f"{m}" + (f" — {desc}" if desc else "")]
        for c in controllers:
            r = summary[(summary["controller"] == c) & (summary["metric"] == m)]
            if r.empty:
                cells.append("–")
            else:
                r0 = r.iloc[0]
                cells.append(" / ".join(_fmt(float(r0[k])) for k in ("mean", "median",
                                                                      "worst")))
        rows.append(cells)
    parts.append(_table(["metric"] + list(controllers), rows))
    if figures:
        parts.append("<h2>Figures</h2>")
        for caption, path in figures:
            parts.append(f"<figure>{_image(path)}<figcaption>{html.escape(caption)}"
                         "</figcaption></figure>")
    failed = runs[runs["status"] != "ok"]
    if len(failed):
        parts.append("<h2 class='bad'>Failed runs</h2>")
        parts.append(_table(["instance", "controller", "error"],
                            [[r["instance"], r["controller"], r["error"]]
                             for _, r in failed.head(100).iterrows()]))
    if len(runs) <= 60:
        parts.append("<h2>Runs</h2>")
        cols = ["instance", "seed", "controller", "scenario", "robots", "status"]
        cols += [m for m in HEADLINE_METRICS if m in runs.columns]
        parts.append(_table(cols, runs[cols].itertuples(index=False, name=None)))  # type: ignore[arg-type]
    else:
        parts.append(f"<p>{len(runs)} runs: see <code>runs.csv</code>.</p>")
    parts.append("<h2>Experiment file</h2>")
    parts.append(f"<pre>{html.escape(experiment.text)}</pre>")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(path: str | Path, experiment: Experiment, runs: pd.DataFrame,
                 summary: pd.DataFrame, controllers: Sequence[str],
                 figures: Sequence[tuple[str, Path]] = ()) -> Path:
    """Write :func:`render_report` to ``path`` atomically; return the path."""
    path = Path(path)
    text = render_report(experiment, runs, summary, controllers, figures)
    atomic_write(path, lambda fh: fh.write(text))
    return path
