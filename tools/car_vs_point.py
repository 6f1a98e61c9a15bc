"""Where cars differ from point robots: ``python tools/car_vs_point.py EXPERIMENT.toml [FIG]``.

Runs every controller of a car experiment (default ``experiments/paper_car.toml``,
its first instance, with its seed) on its cars and on point robots of the same speed limit
(the same scenario with ``SingleIntegrator(max_speed)`` and no headings), and prints
per controller: the largest distance between the car's reference point and the
point robot at the same time, per robot [m]; the samples at the steering limit and
in reverse, per robot; the lead's time to goal [s], the team's path length [m], the
largest constraint-edge distance [m] and the edge-samples with ``g >= 0``, car
against point. With ``FIG`` (a ``.png`` path) it also draws both teams' paths, one
panel per controller. Run it as ``PYTHONPATH=. python tools/car_vs_point.py`` from
the repository root to measure this checkout.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np

import qpformation as qf
from qpformation.experiment import load_experiment


def compare(path: str | Path) -> dict[str, dict[str, Any]]:
    """The car and point runs of every controller of the experiment at ``path``, and their facts."""
    exp = load_experiment(path)
    car = exp.scenario(0)
    names = car.robot.input_names
    if "steering" not in names:
        raise SystemExit(f"{path}: the robots are {type(car.robot).__name__}, not cars")
    point = car.replace(robot=qf.SingleIntegrator(car.robot.max_speed), headings=None)
    limit = car.robot.max_steering_angle  # type: ignore[attr-defined]
    out: dict[str, dict[str, Any]] = {}
    for spec in exp.controllers:
        rc = qf.simulate(car, spec.make(), seed=exp.seed_of(0))
        rp = qf.simulate(point, spec.make(), seed=exp.seed_of(0))
        steer = rc.inputs[..., names.index("steering")]
        speed = rc.inputs[..., names.index("v")]
        sc, sp = qf.metrics.summary(rc), qf.metrics.summary(rp)
        out[spec.label] = {
            "car": rc, "point": rp,
            "deviation": np.linalg.norm(rc.positions - rp.positions, axis=-1).max(axis=0),
            "at_limit": np.isclose(np.abs(steer), limit, rtol=1e-9, atol=0).sum(axis=0),
            "reverse": (speed < -1e-12 * car.robot.max_speed).sum(axis=0),
            "time_to_goal": (sc["lead_time_to_goal"], sp["lead_time_to_goal"]),
            "path_length": (sc["path_length"], sp["path_length"]),
            "max_distance": (sc["max_distance"], sp["max_distance"]),
            "unsafe_steps": (sc["unsafe_steps"], sp["unsafe_steps"]),
            "final_error": (max(sc["final_formation_error"], sc["lead_goal_distance"]),
                            max(sp["final_formation_error"], sp["lead_goal_distance"])),
        }
    return out


def main(argv: list[str]) -> None:
    path = argv[0] if argv else "experiments/paper_car.toml"
    facts = compare(path)
    print(f"{path} (package {qf.__file__})")
    for label, f in facts.items():
        robots = f["car"].robots
        print(f"\n{label}")
        print("  largest car-point distance [m]: " + ", ".join(
            f"{r} {d:.3f}" for r, d in zip(robots, f["deviation"])))
        print("  samples at the steering limit:  " + ", ".join(
            f"{r} {k}" for r, k in zip(robots, f["at_limit"])))
        print("  samples in reverse:             " + ", ".join(
            f"{r} {k}" for r, k in zip(robots, f["reverse"])))
        for key, unit in (("time_to_goal", "s"), ("path_length", "m"),
                          ("max_distance", "m"), ("unsafe_steps", ""), ("final_error", "m")):
            c, p = f[key]
            print(f"  {key + ' (car / point)':31s} {c:.4g} / {p:.4g} {unit}")
    if len(argv) > 1:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(1, len(facts), figsize=(5 * len(facts), 5), squeeze=False)
        for ax, (label, f) in zip(axes[0], facts.items()):
            for i, r in enumerate(f["car"].robots):
                line, = ax.plot(*f["car"].positions[:, i].T, label=f"{r} car")
                ax.plot(*f["point"].positions[:, i].T, ls="--", color=line.get_color(),
                        label=f"{r} point")
            ax.set_title(label)
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
            ax.set_aspect("equal")
            ax.legend(fontsize="x-small")
        fig.tight_layout()
        fig.savefig(argv[1], dpi=120)
        print(f"\nfigure: {argv[1]}")


if __name__ == "__main__":
    main(sys.argv[1:])
