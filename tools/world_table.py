"""Per controller, the worst g of each constraint kind in a shipped world experiment.

    PYTHONPATH=. python tools/world_table.py corridor

Prints, for every controller of the experiment's first instance: the largest ``g`` of
its range, obstacle and collision constraints [m²], the smallest clearance of any robot
from the world's obstacles [m], and when the lead is within 5 cm of its goal [s].
"""

from __future__ import annotations

import sys

import numpy as np

import qpformation as qf
from qpformation.experiment import experiment_path, load_experiment

KINDS = ("RangeConstraint", "ObstacleConstraint", "CollisionConstraint")


def main(name: str) -> None:
    """Print the table of experiment ``name`` (a shipped name or a file)."""
    ex = load_experiment(experiment_path(name))
    sc = ex.scenario(0)
    kinds = np.array([type(c).__name__ for c in sc.constraints])
    world = sc.network.navigation[0].world
    goal = np.asarray(sc.formation.goal)
    print("| controller | max g range | max g obstacle | max g collision "
          "| min clearance [m] | lead at goal [s] |")
    print("|---|---|---|---|---|---|")
    for spec in ex.controllers:
        res = qf.simulate(sc, spec.make())
        g = res.constraint_values
        worst = [f"{g[:, kinds == k].max():.4g}" if (kinds == k).any() else "-" for k in KINDS]
        clear = world.clearance(res.positions.reshape(-1, 2)).min()
        near = np.linalg.norm(res.positions[:, sc.network.lead] - goal, axis=1) < 0.05
        at = f"{res.t[np.argmax(near)]:.2f}" if near.any() else "never"
        print(f"| {spec.label} | {' | '.join(worst)} | {clear:.2g} | {at} |")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "corridor")
