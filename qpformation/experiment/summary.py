"""The tables of a comparison: every metric described, the statistics, their text.

:data:`METRICS` describes every column :func:`qpformation.metrics.summary` writes
(its unit and which direction is worse); :func:`summarise` turns the rows of
``runs.csv`` into per-controller statistics; :func:`summary_markdown` and
:func:`comparison_table` render them; :func:`format_value` is the one way a number
is shown, in every table, text and page.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from .._text import text_table
from .spec import ExperimentSpec

__all__ = [
    "HEADLINE_METRICS",
    "ID_COLUMNS",
    "METRICS",
    "TIMING_COLUMNS",
    "Metric",
    "comparison_table",
    "describe",
    "format_value",
    "headlines",
    "metric_label",
    "runs_frame",
    "scope",
    "summarise",
    "summary_markdown",
    "worst_runs",
]

ID_COLUMNS = ("experiment", "instance", "seed", "controller", "controller_name", "scenario",
              "robots", "status", "error", "warnings")
"""The columns of ``runs.csv`` before the metrics."""

TIMING_COLUMNS = ("control_time_median", "control_time_max")
"""Wall-clock columns: the only ones that differ between two executions of a run."""


@dataclass(frozen=True)
class Metric:
    """What a metric column measures.

    Attributes
    ----------
    description : str
        One line a reader understands.
    unit : str
        Its unit (``"m"``, ``"s"``, ``"m²"``, ``"1/s"``; ``""`` for a count).
    worse : str
        ``"max"`` if a larger value is worse, ``"min"`` if a smaller one is.

    Examples
    --------
    >>> from qpformation.experiment import METRICS, Metric
    >>> isinstance(METRICS["max_g"], Metric), METRICS["max_g"].unit
    (True, 'm²')
    """

    description: str
    unit: str
    worse: str = "max"


METRICS: dict[str, Metric] = {
    "max_g": Metric("largest constraint value g over the run (g ≥ 0: violated)", "m²"),
    "max_distance": Metric("largest distance between the robots of a constraint edge", "m"),
    "violation_time": Metric("time some constraint was violated (g ≥ 0), summed over the "
                             "edges", "edge·s"),
    "unsafe_steps": Metric("samples with g ≥ 0, summed over the edges", "samples"),
    "broken_steps": Metric("samples with g > 0 (a constraint broken), summed over the edges",
                           "samples"),
    "range_violations": Metric("samples with g > 0 of a range constraint, summed over the "
                               "range edges", "samples"),
    "obstacle_hits": Metric("samples with g > 0 of an obstacle constraint (a robot inside "
                            "an obstacle), summed over the obstacle edges", "samples"),
    "collisions": Metric("samples with g > 0 of a collision constraint (two robots closer "
                         "than their collision distance), summed over the collision edges",
                         "samples"),
    "min_obstacle_clearance": Metric("smallest distance of a robot to the edge of an "
                                     "obstacle it keeps out of (< 0: inside)", "m", "min"),
    "min_pair_distance": Metric("smallest distance between the two robots of a collision "
                                "constraint (with the scenario's Collisions: of any two "
                                "robots)", "m", "min"),
    "max_distance_ratio": Metric("largest range-edge distance over the edge's radius", ""),
    "entered_unsafe": Metric("1 if some robot was ever in the UNSAFE mode, else 0", ""),
    "time_safe": Metric("time in the SAFE mode, summed over the robots", "robot·s", "min"),
    "time_critical": Metric("time in the CRITICAL mode, summed over the robots", "robot·s"),
    "time_unsafe": Metric("time in the UNSAFE mode, summed over the robots", "robot·s"),
    "mode_switches": Metric("mode changes, summed over the robots", ""),
    "chattering_rate": Metric("mode changes per second while some robot is CRITICAL or "
                              "UNSAFE", "1/s"),
    "lead_goal_distance": Metric("the lead's final distance to its goal", "m"),
    "lead_time_to_goal": Metric("the lead's first time within 1 cm of its goal (never: "
                                "\"never\")", "s"),
    "lead_at_goal": Metric("1 if the lead came within 1 cm of its goal, else 0 (the mean: "
                           "the share of runs)", "", "min"),
    "final_formation_error": Metric("largest final distance of a follower to its "
                                    "set-point", "m"),
    "path_length": Metric("distance travelled, summed over the robots", "m"),
    "control_effort": Metric("∫ Σ‖v‖² dt of the applied velocities", "m²/s"),
    "control_time_median": Metric("controller wall time per team step, median", "s"),
    "control_time_max": Metric("controller wall time per team step, worst", "s"),
    "out_of_sight_time": Metric("time the two robots of a constraint edge were farther "
                                "apart than the sensing range, summed over the edges",
                                "edge·s"),
    "price_of_safety": Metric("Σ over the robots of ‖u − u_nom‖², the commands' deviation "
                              "from eq. 3, mean over the steps", "m²/s²"),
    "price_of_safety_max": Metric("the same, largest over the steps", "m²/s²"),
    "held_views": Metric("views at which a robot held an old view of a neighbour "
                         "(out of range, lost or silent)", "samples"),
    "teams": Metric("formation trees of the scenario (a robot alone is one)", ""),
    "teams_at_goal": Metric("teams whose lead is within 1 cm of its goal at the end", "",
                            "min"),
    "time_all_at_goal": Metric("first time every lead was within 1 cm of its goal (never: "
                               "\"never\")", "s"),
    "deadlocked": Metric("leads short of their goal at the end that moved less than 5 cm "
                         "over the last 10 s", ""),
    "overlaps": Metric("pair-samples with two robots closer than the scenario's "
                       "Collisions.min_distance (every pair of robots)", "samples"),
    "exact_decisions": Metric("robot steps whose QP the backend left without a verdict "
                              "and the exact 2-variable solution decided (OSQP after a "
                              "stall)", "samples"),
}
"""Every team-wide column of ``runs.csv`` after :data:`ID_COLUMNS`."""

_PER_ITEM: dict[str, Metric] = {
    "max_g": Metric("largest g of edge {}", "m²"),
    "max_distance": Metric("largest distance of edge {}", "m"),
    "violation_time": Metric("time edge {} was violated (g ≥ 0)", "s"),
    "time_safe": Metric("time robot {} was SAFE", "s", "min"),
    "time_critical": Metric("time robot {} was CRITICAL", "s"),
    "time_unsafe": Metric("time robot {} was UNSAFE", "s"),
    "mode_switches": Metric("mode changes of robot {}", ""),
    "formation_error": Metric("final distance of robot {} to its set-point", "m"),
    "path_length": Metric("distance travelled by robot {}", "m"),
    "final_formation_error": Metric("largest final distance of a follower of lead {} to its "
                                    "set-point", "m"),
    "lead_time_to_goal": Metric("lead {}'s first time within 1 cm of its goal", "s"),
}

HEADLINE_METRICS = ("max_g", "max_distance", "max_distance_ratio", "broken_steps",
                    "range_violations", "obstacle_hits", "collisions",
                    "min_obstacle_clearance", "min_pair_distance", "overlaps",
                    "violation_time", "time_unsafe", "time_critical",
                    "mode_switches", "chattering_rate", "lead_at_goal", "lead_time_to_goal",
                    "lead_goal_distance", "teams", "teams_at_goal", "time_all_at_goal",
                    "deadlocked", "final_formation_error", "path_length",
                    "control_effort", "control_time_median", "control_time_max")
"""The team-wide metrics of the summaries, in order."""



def describe(column: str) -> Metric:
    """The :class:`Metric` of a ``runs.csv`` column (per-edge ``key[E]`` included).

    Raises
    ------
    KeyError
        ``column`` is not a metric column.
    """
    if column in METRICS:
        return METRICS[column]
    key, _, rest = column.partition("[")
    if rest.endswith("]") and key in _PER_ITEM:
        m = _PER_ITEM[key]
        return Metric(m.description.format(rest[:-1]), m.unit, m.worse)
    raise KeyError(column)


def format_value(x: Any) -> str:
    """A value as every table shows it: 4 significant digits, ``–`` for NaN, ``never`` for +inf.

    Integers (and floats that are whole numbers in integer columns) print as integers.

    Examples
    --------
    >>> import math
    >>> from qpformation.experiment import format_value
    >>> format_value(0.123456), format_value(math.inf), format_value(True)
    ('0.1235', 'never', '1')
    """
    if isinstance(x, (bool, np.bool_)):
        return str(int(x))
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        if math.isnan(x):
            return "–"
        if math.isinf(x):
            return "never" if x > 0 else "-inf"
        return f"{x:.4g}"
    return str(x)


def runs_frame(rows: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    """The rows as a DataFrame: :data:`ID_COLUMNS`, team-wide metrics, then per-edge/robot.

    Per-edge and per-robot columns are the union over the rows (empty where absent).
    """
    cols = list(ID_COLUMNS)
    seen = set(cols)
    team: list[str] = []
    per: list[str] = []
    for row in rows:
        for k in row:
            if k not in seen:
                seen.add(k)
                (per if "[" in k else team).append(k)
    return pd.DataFrame(list(rows), columns=cols + team + per)


def _worst(values: pd.Series, metric: str) -> float:
    worse = METRICS[metric].worse if metric in METRICS else "max"
    vals = values.astype(float)
    if metric == "lead_time_to_goal":
        vals = vals.fillna(math.inf)
    vals = vals.dropna()
    if vals.empty:
        return math.nan
    return float(vals.max() if worse == "max" else vals.min())


def summarise(runs: pd.DataFrame, controllers: Sequence[str] | None = None) -> pd.DataFrame:
    """Per controller and team-wide metric: runs, mean, median and worst (long format).

    Only successful runs enter the statistics; ``lead_time_to_goal`` is NaN for a
    run whose lead never arrived: mean and median skip it, ``worst`` is ``inf``.

    Parameters
    ----------
    runs : DataFrame
        Rows of ``runs.csv``.
    controllers : sequence of str, optional
        Controller labels, in order (default: order of appearance).

    Returns
    -------
    DataFrame
        Columns ``controller, metric, runs, mean, median, worst``.

    Examples
    --------
    >>> import tempfile
    >>> from qpformation.experiment import compare, parse_experiment
    >>> experiment = parse_experiment('''
    ... [experiment]
    ... name = "tiny"
    ... seed = 1
    ... [scenario]
    ... builtin = "paper_line"
    ... duration = 2.0
    ... [[controllers]]
    ... name = "closed-form"
    ... [[controllers]]
    ... name = "qp-exact"
    ... ''')
    >>> folder = tempfile.mkdtemp()
    >>> done = compare(experiment, folder, jobs=1, progress=False, figures=False, report=False)
    >>> from qpformation.experiment import read_runs, summarise
    >>> table = summarise(read_runs(folder))
    >>> sorted(set(table["controller"]))
    ['closed-form', 'qp-exact']
    """
    if controllers is None:
        controllers = list(dict.fromkeys(runs["controller"]))
    metrics_ = [m for m in HEADLINE_METRICS if m in runs.columns]
    metrics_ += [c for c in runs.columns if c not in ID_COLUMNS and "[" not in c
                 and c not in metrics_ and c != "unsafe_steps"]
    out = []
    for c in controllers:
        sub = runs[(runs["controller"] == c) & (runs["status"] == "ok")]
        for m in metrics_:
            vals = sub[m].astype(float)
            out.append({"controller": c, "metric": m, "runs": int(vals.notna().sum()),
                        "mean": float(vals.mean()) if vals.notna().any() else math.nan,
                        "median": float(vals.median()) if vals.notna().any() else math.nan,
                        "worst": _worst(sub[m], m) if len(sub) else math.nan})
    return pd.DataFrame(out, columns=["controller", "metric", "runs", "mean", "median", "worst"])


def headlines(runs: pd.DataFrame, controllers: Sequence[str]) -> list[dict[str, Any]]:
    """Per controller: runs, failed runs, runs that entered the unsafe region, worst g.

    Parameters
    ----------
    runs : DataFrame
        Rows of ``runs.csv``.
    controllers : sequence of str
        Controller labels, in order.

    Returns
    -------
    list of dict
        ``controller``, ``runs``, ``failed``, ``entered_unsafe`` (runs in which some
        robot was ever UNSAFE), ``violated`` (runs with some ``g >= 0`` sample),
        ``broken`` (runs with some ``g > 0`` sample: a constraint broken) and
        ``worst_g`` (largest ``g`` of any run [m²] for range constraints).

    Examples
    --------
    >>> import tempfile
    >>> from qpformation.experiment import compare, parse_experiment
    >>> experiment = parse_experiment('''
    ... [experiment]
    ... name = "tiny"
    ... seed = 1
    ... [scenario]
    ... builtin = "paper_line"
    ... duration = 2.0
    ... [[controllers]]
    ... name = "closed-form"
    ... [[controllers]]
    ... name = "qp-exact"
    ... ''')
    >>> folder = tempfile.mkdtemp()
    >>> done = compare(experiment, folder, jobs=1, progress=False, figures=False, report=False)
    >>> from qpformation.experiment import headlines, read_runs
    >>> rows = headlines(read_runs(folder), ["closed-form", "qp-exact"])
    >>> [(h["controller"], h["runs"]) for h in rows]
    [('closed-form', 1), ('qp-exact', 1)]
    """
    out = []
    for c in controllers:
        sub = runs[runs["controller"] == c]
        ok = sub[sub["status"] == "ok"]
        entered = int((ok["entered_unsafe"].astype(float) > 0).sum()) \
            if "entered_unsafe" in ok else 0
        violated = int((ok["unsafe_steps"].astype(float) > 0).sum()) \
            if "unsafe_steps" in ok else 0
        broken = int((ok["broken_steps"].astype(float) > 0).sum()) \
            if "broken_steps" in ok else 0
        worst = float(ok["max_g"].astype(float).max()) if len(ok) and "max_g" in ok \
            else math.nan
        out.append({"controller": c, "runs": len(sub), "failed": int(len(sub) - len(ok)),
                    "entered_unsafe": entered, "violated": violated, "broken": broken,
                    "worst_g": worst})
    return out


def worst_runs(runs: pd.DataFrame, controllers: Sequence[str], metric: str = "max_g",
               count: int = 3) -> dict[str, pd.DataFrame]:
    """Per controller, its ``count`` worst successful runs by ``metric`` (worst first).

    Parameters
    ----------
    runs : DataFrame
        Rows of ``runs.csv``.
    controllers : sequence of str
        Controller labels.
    metric : str
        A column of :data:`METRICS` (default ``max_g``: nearest to, or furthest past,
        a constraint's boundary).
    count : int
        Runs per controller.

    Examples
    --------
    >>> import tempfile
    >>> from qpformation.experiment import compare, parse_experiment
    >>> experiment = parse_experiment('''
    ... [experiment]
    ... name = "tiny"
    ... seed = 1
    ... [scenario]
    ... builtin = "paper_line"
    ... duration = 2.0
    ... [[controllers]]
    ... name = "closed-form"
    ... [[controllers]]
    ... name = "qp-exact"
    ... ''')
    >>> folder = tempfile.mkdtemp()
    >>> done = compare(experiment, folder, jobs=1, progress=False, figures=False, report=False)
    >>> from qpformation.experiment import read_runs, worst_runs
    >>> worst = worst_runs(read_runs(folder), ["closed-form", "qp-exact"], count=1)
    >>> sorted(worst), len(worst["qp-exact"])
    (['closed-form', 'qp-exact'], 1)
    """
    worse = METRICS[metric].worse if metric in METRICS else "max"
    out = {}
    for c in controllers:
        ok = runs[(runs["controller"] == c) & (runs["status"] == "ok")]
        if metric not in ok or ok.empty:
            continue
        vals = ok[metric].astype(float)
        order = vals.sort_values(ascending=(worse == "min"), na_position="last").index
        out[c] = ok.loc[order[:count]]
    return out


def _cell(summary: pd.DataFrame, controller: str, metric: str, single: bool) -> str:
    r = summary[(summary["controller"] == controller) & (summary["metric"] == metric)]
    if r.empty:
        return "–"
    r0 = r.iloc[0]
    if single or int(r0["runs"]) <= 1:
        return format_value(float(r0["worst"]))
    return " / ".join(format_value(float(r0[k])) for k in ("mean", "median", "worst"))


def metric_label(metric: str) -> str:
    """``"name [unit]"`` (no brackets for a count)."""
    unit = METRICS[metric].unit if metric in METRICS else ""
    return f"{metric} [{unit}]" if unit else metric


def scope(experiment: ExperimentSpec, seed: bool = True) -> str:
    """What ``experiment`` runs, in one sentence: instances, controllers, runs and seed.

    A controller limited to its first ``N`` instances (``[[controllers]] instances``)
    is named with its ``N``. ``seed=False``: without the seed and the full stop.
    """
    n_inst = experiment.instances
    ctrls = experiment.controllers
    inst = f"{n_inst} scenario instance{'s' if n_inst > 1 else ''}"
    end = f" (experiment seed {experiment.seed})." if seed else ""
    limited: dict[int, list[str]] = {}
    for c in ctrls:
        if c.instances < n_inst:
            limited.setdefault(c.instances, []).append(c.label)
    if not limited:
        return (f"{inst} × {len(ctrls)} controller{'s' if len(ctrls) > 1 else ''} = "
                f"{experiment.runs} run{'s' if experiment.runs > 1 else ''}{end}")
    parts = [f"{', '.join(labels)} on the first {n}" for n, labels in sorted(limited.items())]
    rest = len(ctrls) - sum(len(v) for v in limited.values())
    others = f"; the other {rest} on all {n_inst}" if rest else ""
    return (f"{inst}, {len(ctrls)} controllers, {experiment.runs} runs: "
            f"{'; '.join(parts)}{others}{end}")


def summary_markdown(experiment: ExperimentSpec, runs: pd.DataFrame, summary: pd.DataFrame,
                     controllers: Sequence[str]) -> str:
    """The text of ``summary.md``.

    A single-instance experiment shows each run's value; a sweep shows mean / median
    / worst over its successful runs.

    Parameters
    ----------
    experiment : ExperimentSpec
    runs : DataFrame
        Rows of ``runs.csv``.
    summary : DataFrame
        :func:`summarise` of ``runs``.
    controllers : sequence of str
        Controller labels, in order.

    Examples
    --------
    >>> import tempfile
    >>> from qpformation.experiment import compare, parse_experiment
    >>> experiment = parse_experiment('''
    ... [experiment]
    ... name = "tiny"
    ... seed = 1
    ... [scenario]
    ... builtin = "paper_line"
    ... duration = 2.0
    ... [[controllers]]
    ... name = "closed-form"
    ... [[controllers]]
    ... name = "qp-exact"
    ... ''')
    >>> folder = tempfile.mkdtemp()
    >>> done = compare(experiment, folder, jobs=1, progress=False, figures=False, report=False)
    >>> from qpformation.experiment import summary_markdown
    >>> text = summary_markdown(experiment, done.runs, done.summary, ["closed-form", "qp-exact"])
    >>> text.splitlines()[0]
    '# tiny'
    """
    lines = [f"# {experiment.name}", ""]
    if experiment.description:
        lines += [experiment.description.strip(), ""]
    lines += [scope(experiment), ""]
    lines += ["## Safety", ""]
    hl = headlines(runs, controllers)
    for h in hl:
        ok = h["runs"] - h["failed"]
        lines.append(
            f"- **{h['controller']}**: {h['entered_unsafe']} of {ok} runs entered the unsafe "
            f"region (some robot UNSAFE; {h['violated']} with some g ≥ 0, {h['broken']} with "
            f"some g > 0); worst constraint "
            f"value max g = {format_value(h['worst_g'])} m²"
            + (f"; {h['failed']} runs failed" if h["failed"] else "") + ".")
    single = not experiment.is_sweep
    lines += ["", "## Metrics (the run's value)" if single else
              "## Metrics (mean / median / worst over successful runs)", ""]
    lines.append("| metric | " + " | ".join(controllers) + " | what it measures |")
    lines.append("|---|" + "---|" * len(controllers) + "---|")
    lines.append("| runs | " + " | ".join(str(h["runs"]) for h in hl)
                 + " | runs of the controller, failed ones included |")
    for m in dict.fromkeys(summary["metric"]):
        cells = [_cell(summary, c, m, single) for c in controllers]
        desc = METRICS[m].description if m in METRICS else ""
        lines.append(f"| {metric_label(m)} | " + " | ".join(cells) + f" | {desc} |")
    errors = runs[runs["status"] != "ok"]
    if len(errors):
        lines += ["", "## Failed runs", ""]
        for _, r in errors.head(50).iterrows():
            lines.append(f"- instance {r['instance']}, {r['controller']}: {r['error']}")
        if len(errors) > 50:
            lines.append(f"- ... and {len(errors) - 50} more (runs.csv)")
    return "\n".join(lines) + "\n"


def comparison_table(runs: pd.DataFrame, summary: pd.DataFrame, controllers: Sequence[str],
                     sweep: bool) -> str:
    """The terminal's comparison table: metrics × controllers, at most 100 columns wide.

    Controllers that do not fit beside the metric names go into further blocks
    (:func:`qpformation._text.text_table`).

    Parameters
    ----------
    runs, summary : DataFrame
        Rows of ``runs.csv`` and their :func:`summarise`.
    controllers : sequence of str
        Controller labels (the columns).
    sweep : bool
        Show means over the runs (True) or the single run's value (False).

    Examples
    --------
    >>> import tempfile
    >>> from qpformation.experiment import compare, parse_experiment
    >>> experiment = parse_experiment('''
    ... [experiment]
    ... name = "tiny"
    ... seed = 1
    ... [scenario]
    ... builtin = "paper_line"
    ... duration = 2.0
    ... [[controllers]]
    ... name = "closed-form"
    ... [[controllers]]
    ... name = "qp-exact"
    ... ''')
    >>> folder = tempfile.mkdtemp()
    >>> done = compare(experiment, folder, jobs=1, progress=False, figures=False, report=False)
    >>> from qpformation.experiment import comparison_table
    >>> text = comparison_table(done.runs, done.summary, ["closed-form", "qp-exact"], sweep=False)
    >>> text.splitlines()[0].split()
    ['one', 'run', 'per', 'controller:']
    """
    stat = "mean" if sweep else "worst"  # one run: its value (a lead never there: "never")
    rows = [["metric"] + list(controllers)]
    hl = {x["controller"]: x for x in headlines(runs, controllers)}
    for h in ("runs", "failed", "entered_unsafe"):
        rows.append([h] + [str(hl[c][h]) for c in controllers])
    present = set(summary["metric"])
    for m in HEADLINE_METRICS:
        if m not in present:
            continue
        cells = []
        for c in controllers:
            r = summary[(summary["controller"] == c) & (summary["metric"] == m)]
            cells.append(format_value(float(r.iloc[0][stat])) if len(r) else "–")
        rows.append([m] + cells)
    counts = {hl[c]["runs"] - hl[c]["failed"] for c in controllers}   # the means' runs
    if not sweep:
        title = "one run per controller"
    elif len(counts) == 1:
        title = f"mean over {counts.pop()} runs per controller"
    else:
        title = "mean over each controller's successful runs (runs - failed)"
    return f"{title}:\n" + text_table(rows)
