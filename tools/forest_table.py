"""Per controller, the safety and arrival of a compared world sweep, from runs.csv alone.

    python tools/forest_table.py results/forest

Prints a Markdown table: for every controller, the runs with some collision, obstacle
hit and range violation (and the samples × constraints with g > 0 of each kind, summed
over the runs: the columns ``collisions``, ``obstacle_hits``, ``range_violations`` of
``qpformation.metrics.summary``), the worst g, the smallest clearance from an obstacle
and the smallest distance of a collision pair, how many leads reach their goal, their
mean time to goal, and the mean time to goal on the instances where every controller's
lead arrives.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd


def table(folder: Path) -> pd.DataFrame:
    """One row per controller, in the order of ``runs.csv``."""
    runs = pd.read_csv(folder / "runs.csv")
    ok = runs[runs["status"] == "ok"]
    arrived = ok.pivot(index="instance", columns="controller", values="lead_time_to_goal")
    every = arrived.index[np.isfinite(arrived).all(axis=1)]
    rows = []
    for label in dict.fromkeys(runs["controller"]):
        sub = ok[ok["controller"] == label]
        ttg = sub.set_index("instance")["lead_time_to_goal"]
        row: dict[str, object] = {"controller": label, "runs": len(sub),
                                  "failed": int((runs["controller"] == label).sum() - len(sub))}
        for key in ("collisions", "obstacle_hits", "range_violations"):
            row[key] = f"{int((sub[key] > 0).sum())} ({int(sub[key].sum())})"
        row["worst g [m²]"] = f"{sub['max_g'].max():.3g}"
        row["min clearance [m]"] = f"{sub['min_obstacle_clearance'].min():.3g}"
        row["min pair distance [m]"] = f"{sub['min_pair_distance'].min():.3g}"
        row["lead at goal"] = f"{int(sub['lead_at_goal'].sum())}/{len(sub)}"
        row["mean time to goal [s]"] = f"{ttg[np.isfinite(ttg)].mean():.2f}"
        row[f"same {len(every)} runs [s]"] = f"{ttg.loc[every].mean():.2f}"
        rows.append(row)
    return pd.DataFrame(rows)


if __name__ == "__main__":
    out = table(Path(sys.argv[1] if len(sys.argv) > 1 else "results/forest"))
    cols = list(out.columns)
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for _, r in out.iterrows():
        print("| " + " | ".join(str(r[c]) for c in cols) + " |")
