"""The tables of a compared experiment read from its folder alone: safety, and a world's kinds.

``qpformation table DIR --kind safety|world`` prints one as Markdown:

- ``safety`` (:func:`safety_table`): per sensing (perfect, imperfect) and controller,
  the runs with some ``g > 0``, the worst ``g`` and the worst edge over its radius; on
  the instances whose faults are all transient (no ``Fail``), how often the lead
  reaches its goal and, of the runs in which the reference controller's lead does (on
  the instances both ran), how often this one's does, its mean time to goal and the
  reference's on the same runs; and the mode switches. The Monte Carlo's table.
- ``world`` (:func:`world_table`): per controller, its runs, the runs with some
  collision, obstacle hit and range violation (the samples × constraints with ``g > 0``
  of each kind, summed over the runs, in brackets), the worst ``g``, the smallest
  clearance from an obstacle and distance of a collision pair, the leads at their goal
  and their mean time to goal; and, on the instances shared with the reference where
  both leads arrive, how many those are, its mean time to goal there and the
  reference's. The forest's and the corridor's table.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import ExperimentError, QPFormationWarning
from ..model.faults import Fail
from .build import load_experiment
from .summary import format_value

__all__ = ["TABLES", "markdown", "safety_table", "table", "world_table"]


def _runs(folder: Path, reference: str) -> pd.DataFrame:
    path = Path(folder) / "runs.csv"
    if not path.is_file():
        raise ExperimentError(f"{folder}: no runs.csv (not a compare folder, or not finished)")
    runs = pd.read_csv(path)
    if reference not in set(runs["controller"]):
        raise ExperimentError(f"{path}: no controller {reference!r}; controllers are "
                              f"{list(dict.fromkeys(runs['controller']))}")
    return runs


def safety_table(folder: str | Path, reference: str = "closed-form") -> pd.DataFrame:
    """One row per (sensing, controller) of the compare folder ``folder`` (see the module)."""
    folder = Path(folder)
    runs = _runs(folder, reference)
    exp = load_experiment(folder / "experiment.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", QPFormationWarning)
        facts = {k: exp.scenario(k) for k in sorted(set(runs["instance"]))}
    runs["noisy"] = runs["instance"].map(lambda k: facts[k].sensing is not None)
    runs["transient"] = runs["instance"].map(
        lambda k: not any(isinstance(f, Fail) for f in facts[k].faults))
    ref = runs[runs["controller"] == reference].set_index("instance")["lead_time_to_goal"]
    rows = []
    for (noisy, label), sub in runs.groupby(["noisy", "controller"], sort=False):
        ttg = sub.set_index("instance")["lead_time_to_goal"]
        tr = sub[sub["transient"]]["instance"]
        shared = tr[tr.isin(ref.index)]          # a controller may run fewer instances
        base = ref.loc[shared][np.isfinite(ref.loc[shared])]
        both = base.index[np.isfinite(ttg.loc[base.index])]
        rows.append({
            "sensing": "imperfect" if noisy else "perfect", "controller": label,
            "runs": len(sub), "runs with g > 0": int((sub["broken_steps"] > 0).sum()),
            "worst g [m²]": sub["max_g"].max(),
            "worst edge / radius": sub["max_distance_ratio"].max(),
            "transient runs": len(tr),
            "lead arrives": int(np.isfinite(ttg.loc[tr]).sum()),
            f"of {reference}'s arrivals": f"{len(both)}/{len(base)}",
            "mean time to goal [s]": ttg.loc[both].mean(),
            f"{reference} on the same runs [s]": ref.loc[both].mean(),
            "mode switches": int(sub["mode_switches"].sum()),
        })
    return pd.DataFrame(rows)


def world_table(folder: str | Path, reference: str = "closed-form") -> pd.DataFrame:
    """One row per controller of the compare folder ``folder``, in its order (see the module)."""
    runs = _runs(Path(folder), reference)
    ok = runs[runs["status"] == "ok"]
    ref = ok[ok["controller"] == reference].set_index("instance")["lead_time_to_goal"]
    rows = []
    for label in dict.fromkeys(runs["controller"]):
        sub = ok[ok["controller"] == label]
        ttg = sub.set_index("instance")["lead_time_to_goal"]
        shared = ttg.index.intersection(ref.index)        # instances both ran, both ok
        both = shared[np.isfinite(ttg.loc[shared]) & np.isfinite(ref.loc[shared])]
        row: dict[str, object] = {"controller": label, "runs": len(sub),
                                  "failed": int((runs["controller"] == label).sum() - len(sub))}
        for key in ("collisions", "obstacle_hits", "range_violations"):
            row[key] = f"{int((sub[key] > 0).sum())} ({int(sub[key].sum())})"
        row["worst g [m²]"] = sub["max_g"].max()
        row["min clearance [m]"] = sub["min_obstacle_clearance"].min()
        row["min pair distance [m]"] = sub["min_pair_distance"].min()
        row["lead at goal"] = f"{int(sub['lead_at_goal'].sum())}/{len(sub)}"
        row["mean time to goal [s]"] = ttg[np.isfinite(ttg)].mean()
        row[f"both arrive, of the runs shared with {reference}"] = f"{len(both)}/{len(shared)}"
        row["its mean time to goal there [s]"] = ttg.loc[both].mean()
        row[f"{reference}'s there [s]"] = ref.loc[both].mean()
        rows.append(row)
    return pd.DataFrame(rows)


#: The tables by ``--kind``.
TABLES = {"safety": safety_table, "world": world_table}


def table(folder: str | Path, kind: str = "safety", reference: str = "closed-form"
          ) -> pd.DataFrame:
    """The table ``kind`` (:data:`TABLES`) of the compare folder ``folder``."""
    if kind not in TABLES:
        raise ExperimentError(f"unknown table kind {kind!r}; known: {sorted(TABLES)}")
    return TABLES[kind](folder, reference)


def markdown(frame: pd.DataFrame) -> str:
    """A table as Markdown, every number through :func:`~.summary.format_value`."""
    cols = list(frame.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in frame.iterrows():
        lines.append("| " + " | ".join(
            format_value(r[c]) if isinstance(r[c], (int, float, np.number)) else str(r[c])
            for c in cols) + " |")
    return "\n".join(lines)
