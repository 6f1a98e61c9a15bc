"""Where a batched Monte Carlo's time goes: the cost of one robot-step, phase by phase.

``qpformation bench --batch`` prints, for each controller of a Monte Carlo experiment
(by default the first instances of the shipped ``montecarlo``: random faulted trees of
4-30 robots, a fifth of them with noisy, late and lossy sensing), run as
``qpformation compare`` runs it (:func:`~qpformation.simulate_batch_iter`, then each
run's summary row and its run file), the wall time per robot-step [µs] of:

- ``law/filter``: ``controller.compute`` (the closed-form law, or the QP filter with
  the law inside it);
- ``sensing``: the sensors' ``observe``;
- ``stepper``: the faults and the robot model's step;
- ``recording``: the rest of the step loop (recording each sample, the checks);
- ``setup+split``: building each chunk's union and splitting its recording back into
  one result per run;
- ``metrics``: :func:`~qpformation.metrics.summary` of every result;
- ``files``: writing every run file (a sweep's run file is its row);
- ``all-in``: all of these, and ``all-in / law`` its ratio to the closed-form law's
  own cost in the same run (the target is at most 2 for the closed-form law).

A robot-step is one robot for one control sample (a chunk's robots times its
samples).
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..analysis import metrics
from ..experiment.build import load_experiment
from ..experiment.planning import Run
from ..experiment.runfiles import write_run
from ..sim.batch import simulate_batch_iter

__all__ = ["PHASES", "cost_rows", "load_average"]

#: The loop's phases as :attr:`SimResult.meta["timing"] <qpformation.SimResult.meta>`
#: names them, and their columns here.
PHASES = {"control": "law/filter", "sensing": "sensing", "stepper": "stepper"}


def cost_rows(instances: int = 200, experiment: str = "montecarlo",
              controllers: Sequence[str] | None = None, batch_size: int | None = None
              ) -> list[dict[str, Any]]:
    """The cost per robot-step of each phase of a batched Monte Carlo, per controller.

    Parameters
    ----------
    instances : int
        The experiment's first ``instances`` scenario instances.
    experiment : str
        A shipped experiment's name or a TOML file (a sweep).
    controllers : sequence of str, optional
        Controller labels (default: every controller of the experiment).
    batch_size : int, optional
        Instances per chunk (default: as ``simulate_batch_iter`` chooses from its
        memory budget).

    Returns
    -------
    list of dict
        One row per controller: robot-steps, mean chunk size, µs per robot-step of
        each phase (see the module's docstring) and ``all-in / law``.
    """
    exp = load_experiment(experiment)
    labels = list(controllers) if controllers is not None else [
        c.label for c in exp.controllers]
    count = min(int(instances), exp.instances)
    scenarios = [exp.scenario(k) for k in range(count)]
    seeds = [exp.seed_of(k) for k in range(count)]
    fp = exp.fingerprint()
    rows: list[dict[str, Any]] = []
    law = None
    folder = Path(tempfile.mkdtemp(prefix="qpformation-costs-"))
    try:
        for index, label in enumerate(labels):
            spec = exp.controller(label)
            spent = dict.fromkeys(("loop", *PHASES), 0.0)
            robot_steps = 0
            chunk_sizes = []
            t_metrics = t_files = 0.0
            t0 = time.perf_counter()
            for j, result in simulate_batch_iter(scenarios, spec.make(), seeds=seeds,
                                                 batch_size=batch_size):
                t1 = time.perf_counter()
                row = metrics.summary(result)
                t2 = time.perf_counter()
                write_run(folder, Run(j, label, index), fp, row, None)
                t3 = time.perf_counter()
                t_metrics += t2 - t1
                t_files += t3 - t2
                timing = result.meta["timing"]
                for key in spent:
                    spent[key] += timing[key]
                chunk_sizes.append(timing["batch"])
                robot_steps += len(result.robots) * len(result.t)
            total = time.perf_counter() - t0
            us = 1e6 / robot_steps
            simulated = total - t_metrics - t_files
            row_out: dict[str, Any] = {
                "controller": label, "robot-steps": robot_steps,
                "batch": sum(chunk_sizes) / len(chunk_sizes)}
            for key, column in PHASES.items():
                row_out[f"{column} [µs]"] = spent[key] * us
            row_out["recording [µs]"] = (spent["loop"] - sum(spent[k] for k in PHASES)) * us
            row_out["setup+split [µs]"] = (simulated - spent["loop"]) * us
            row_out["metrics [µs]"] = t_metrics * us
            row_out["files [µs]"] = t_files * us
            row_out["all-in [µs]"] = total * us
            if law is None and spec.name == "closed-form":
                law = spent["control"] * us
            row_out["all-in / law"] = None if law is None else total * us / law
            rows.append(row_out)
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    return rows


def load_average() -> str:
    """The machine's load averages (1, 5, 15 min), for the table's title."""
    try:
        return ", ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "unknown"
