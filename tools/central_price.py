"""What decentralisation costs, on random faulted trees: ``python tools/central_price.py [N]``.

Runs ``N`` (default 50) :func:`qpformation.scenarios.random_faulted_tree` instances
(4-30 robots, 1-3 faults at once, a quarter of them permanent failures, perfect
sensing, 8 m to the goal, 60 s; seeds 0..N-1) under the closed-form law, the
per-robot filter with either condition and the centralised team QP with either
condition, and prints per controller: runs with a broken constraint (any g > 0), the
worst g, the mean price of safety per step (``metrics.price_of_safety``), its ratio to
the centralised optimum evaluated on the run's own states every 40 samples
(``controllers.central.central_optimum``; pooled over the runs, and the median of the
runs' ratios where the optimum is positive), and on the runs whose faults are all
transient, how many reach the goal and their mean time to goal. The paper-condition
controllers and the closed-form law are set beside the paper-condition optimum, the
sampled ones beside the sampled optimum. Run it from the repository root as
``PYTHONPATH=. python tools/central_price.py``.

``python tools/central_price.py --fault-tolerant-optimum N`` prints instead the per-robot
sampled filter's price over the fault-tolerant team optimum
(``CentralisedQP(safety="sampled", fault_tolerant=True)``) on the filter's own states:
the team QP whose feasible set holds the filter's commands.
"""

from __future__ import annotations

import sys
import warnings

import numpy as np

import qpformation as qf
from qpformation.controllers.central import central_optimum

EVERY = 40


def _controllers() -> list[tuple[str, str, object]]:
    return [("closed-form", "paper", qf.ClosedFormSwitching()),
            ("qp-exact:paper", "paper", qf.QPSafetyFilter()),
            ("qp-exact:sampled", "sampled", qf.QPSafetyFilter(safety="sampled")),
            ("qp-central:paper", "paper", qf.CentralisedQP()),
            ("qp-central:sampled", "sampled", qf.CentralisedQP(safety="sampled")),
            ("qp-central:sampled+ft", "sampled",
             qf.CentralisedQP(safety="sampled", fault_tolerant=True))]


def main(count: int) -> None:
    rows: dict[str, dict[str, list[float]]] = {}
    for seed in range(count):
        n = 4 + seed % 27
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", qf.QPFormationWarning)
            sc = qf.scenarios.random_faulted_tree(n, seed=seed, goal_distance=8.0,
                                                  jitter=0.05, duration=60.0)
        transient = not any(isinstance(f, qf.Fail) for f in sc.faults)
        for label, cond, ctrl in _controllers():
            res = qf.simulate(sc, ctrl)  # type: ignore[arg-type]
            s = qf.metrics.summary(res)
            price = qf.metrics.price_of_safety(res)
            k, opt = central_optimum(res, sc, cond, every=EVERY)
            r = rows.setdefault(label, {key: [] for key in (
                "violated", "max_g", "price", "num", "den", "ratio", "arrived", "ttg")})
            r["violated"].append(float(s["broken_steps"] > 0))
            r["max_g"].append(s["max_g"])
            r["price"].append(s["price_of_safety"])
            r["num"].append(float(price[k].sum()))
            r["den"].append(float(opt.sum()))
            if opt.sum() > 0:
                r["ratio"].append(float(price[k].sum() / opt.sum()))
            if transient:
                r["arrived"].append(float(np.isfinite(s["lead_time_to_goal"])))
                if np.isfinite(s["lead_time_to_goal"]):
                    r["ttg"].append(s["lead_time_to_goal"])
        print(f"instance {seed + 1}/{count} done", file=sys.stderr, flush=True)
        if (seed + 1) % 10 == 0 or seed + 1 == count:
            _table(rows, seed + 1)


def _table(rows: dict[str, dict[str, list[float]]], done: int) -> None:
    print(f"after {done} instances:")
    head = ("controller", "runs g>0", "worst g", "price/step", "ratio pooled",
            "ratio median", "arrived", "time to goal")
    print(" | ".join(head))
    print(" | ".join("---" for _ in head))
    for label, r in rows.items():
        pooled = sum(r["num"]) / sum(r["den"]) if sum(r["den"]) > 0 else float("inf")
        med = float(np.median(r["ratio"])) if r["ratio"] else float("nan")
        print(f"{label} | {int(sum(r['violated']))}/{len(r['violated'])} | "
              f"{max(r['max_g']):.3g} | {np.mean(r['price']):.3g} | {pooled:.3g} | "
              f"{med:.3g} ({len(r['ratio'])} runs) | "
              f"{int(sum(r['arrived']))}/{len(r['arrived'])} | "
              f"{np.mean(r['ttg']) if r['ttg'] else float('nan'):.1f} s")
    print(flush=True)


def fault_tolerant_optimum(count: int) -> None:
    num = den = 0.0
    ratios = []
    for seed in range(count):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", qf.QPFormationWarning)
            sc = qf.scenarios.random_faulted_tree(4 + seed % 27, seed=seed, goal_distance=8.0,
                                                  jitter=0.05, duration=60.0)
        res = qf.simulate(sc, qf.QPSafetyFilter(safety="sampled"))
        k, opt = central_optimum(res, sc, "sampled", every=EVERY, fault_tolerant=True)
        price = qf.metrics.price_of_safety(res)[k]
        num += float(price.sum())
        den += float(opt.sum())
        if opt.sum() > 0:
            ratios.append(float(price.sum() / opt.sum()))
    print(f"qp-exact:sampled / fault-tolerant team optimum on its states: pooled "
          f"{num / den:.3g}, median {np.median(ratios):.3g} ({len(ratios)} runs)")


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--fault-tolerant-optimum":
        fault_tolerant_optimum(int(sys.argv[2]) if len(sys.argv) > 2 else 20)
    else:
        main(int(sys.argv[1]) if len(sys.argv) > 1 else 50)
