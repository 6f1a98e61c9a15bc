"""The safety table of a compared sweep, split by sensing, from its folder alone.

    python tools/safety_table.py results/montecarlo

For every controller, on the instances with perfect sensing and on those with
imperfect sensing apart: runs with some g > 0, the worst g and the worst edge over
its radius; on the instances whose faults are all transient (no Fail), how often
the lead reaches its goal, and of the runs in which the closed-form law's lead
reaches it (on the instances both ran: a controller with ``instances = N`` runs the
first N), how often this controller's does and its mean time to goal against the
closed-form law's on the same runs; and the mode switches.
"""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

import qpformation as qf
from qpformation.experiment import load_experiment


def table(folder: Path, reference: str = "closed-form") -> pd.DataFrame:
    """One row per (sensing, controller)."""
    exp = load_experiment(folder / "experiment.toml")
    runs = pd.read_csv(folder / "runs.csv")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.QPFormationWarning)
        facts = {k: exp.scenario(k) for k in range(exp.instances)}
    runs["noisy"] = runs["instance"].map(lambda k: facts[k].sensing is not None)
    runs["transient"] = runs["instance"].map(
        lambda k: not any(isinstance(f, qf.Fail) for f in facts[k].faults))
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
            "share": len(both) / max(len(base), 1),
            "mean time to goal [s]": ttg.loc[both].mean(),
            f"{reference} on the same runs [s]": ref.loc[both].mean(),
            "mode switches": int(sub["mode_switches"].sum()),
        })
    return pd.DataFrame(rows)


if __name__ == "__main__":
    out = table(Path(sys.argv[1]))
    with pd.option_context("display.width", 250, "display.max_columns", 30):
        print(out.to_string(index=False, float_format=lambda x: f"{x:.4g}"))
