"""Per controller, the safety and arrival of a compared world sweep, from runs.csv alone.

    python tools/forest_table.py results/forest [REFERENCE]

Prints a Markdown table: for every controller, its runs (a controller limited to the
first N instances, ``[[controllers]] instances = N``, has N), the runs with some
collision, obstacle hit and range violation (and the samples × constraints with g > 0
of each kind, summed over the runs: the columns ``collisions``, ``obstacle_hits``,
``range_violations`` of ``qpformation.metrics.summary``), the worst g, the smallest
clearance from an obstacle and the smallest distance of a collision pair, how many
leads reach their goal and their mean time to goal; and, on the instances it shares
with REFERENCE (default ``closed-form``) where both leads arrive, how many those are,
its mean time to goal there and REFERENCE's on the same runs.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd


def table(folder: Path, reference: str = "closed-form") -> pd.DataFrame:
    """One row per controller, in the order of ``runs.csv``."""
    runs = pd.read_csv(folder / "runs.csv")
    ok = runs[runs["status"] == "ok"]
    labels = list(dict.fromkeys(runs["controller"]))
    if reference not in labels:
        raise SystemExit(f"{folder / 'runs.csv'}: no controller {reference!r}; "
                         f"controllers are {labels}")
    ref = ok[ok["controller"] == reference].set_index("instance")["lead_time_to_goal"]
    rows = []
    for label in labels:
        sub = ok[ok["controller"] == label]
        ttg = sub.set_index("instance")["lead_time_to_goal"]
        shared = ttg.index.intersection(ref.index)        # instances both ran, both ok
        both = shared[np.isfinite(ttg.loc[shared]) & np.isfinite(ref.loc[shared])]
        row: dict[str, object] = {"controller": label, "runs": len(sub),
                                  "failed": int((runs["controller"] == label).sum() - len(sub))}
        for key in ("collisions", "obstacle_hits", "range_violations"):
            row[key] = f"{int((sub[key] > 0).sum())} ({int(sub[key].sum())})"
        row["worst g [m²]"] = f"{sub['max_g'].max():.3g}"
        row["min clearance [m]"] = f"{sub['min_obstacle_clearance'].min():.3g}"
        row["min pair distance [m]"] = f"{sub['min_pair_distance'].min():.3g}"
        row["lead at goal"] = f"{int(sub['lead_at_goal'].sum())}/{len(sub)}"
        row["mean time to goal [s]"] = f"{ttg[np.isfinite(ttg)].mean():.2f}"
        row[f"both leads arrive, of the runs shared with {reference}"] = \
            f"{len(both)}/{len(shared)}"
        row["its mean time to goal there [s]"] = f"{ttg.loc[both].mean():.2f}"
        row[f"{reference}'s there [s]"] = f"{ref.loc[both].mean():.2f}"
        rows.append(row)
    return pd.DataFrame(rows)


if __name__ == "__main__":
    args = sys.argv[1:]
    out = table(Path(args[0] if args else "results/forest"), *args[1:2])
    cols = list(out.columns)
    print("| " + " | ".join(cols) + " |")
    print("|" + "---|" * len(cols))
    for _, r in out.iterrows():
        print("| " + " | ".join(str(r[c]) for c in cols) + " |")
