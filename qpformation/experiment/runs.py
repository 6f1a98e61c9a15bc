"""Single runs and chunks of runs of an experiment: what a worker does."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ..analysis import metrics
from ..model.scenario import Scenario
from ..sim.batch import simulate_batch_iter
from ..sim.result import SimResult
from ..sim.run import simulate
from .build import Experiment
from .planning import Run

__all__ = ["run_chunk", "run_one"]


def _row(experiment: Experiment, spec: Any, instance: int, scenario: Any,
         warns: Sequence[str]) -> dict[str, Any]:
    """The identifying columns of a run's row (before its metrics).

    ``scenario`` is None for an instance that could not be built (no name, no robots).
    """
    return {
        "experiment": experiment.name, "instance": int(instance),
        "seed": experiment.seed_of(instance), "controller": spec.label,
        "controller_name": spec.name, "scenario": "" if scenario is None else scenario.name,
        "robots": None if scenario is None else scenario.network.n, "status": "ok",
        "error": "", "warnings": " | ".join(dict.fromkeys(warns)),
    }


def _failed(row: dict[str, Any], exc: BaseException) -> dict[str, Any]:
    row["status"] = "error"
    row["error"] = f"{type(exc).__name__}: {exc}".replace("\n", " ")
    return row


def start_instance(experiment: Experiment, spec: Any, instance: int
           ) -> tuple[dict[str, Any], Scenario | None]:
    """A run's row and its scenario instance, built now.

    An instance that cannot be built is a failed row (``status = "error"``, the
    reason in ``error``) and no scenario: :func:`preflight` builds a sample of a
    large sweep's instances only, so this is where the others fail.
    """
    try:
        scenario, warns = experiment._build(instance)
    except Exception as exc:  # noqa: BLE001 - a run that cannot start is a row, not a crash
        return _failed(_row(experiment, spec, instance, None, ()), exc), None
    return _row(experiment, spec, instance, scenario, warns), scenario


def run_one(experiment: Experiment, instance: int, controller: str,
            keep_result: bool = False) -> tuple[dict[str, Any], SimResult | None]:
    """Simulate one run and return its ``runs.csv`` row (and its result if asked).

    A failed run (an instance that cannot be built, any exception from the
    simulation: an infeasible QP, a solver error) is a row with ``status = "error"``
    and the message in ``error``.

    Parameters
    ----------
    experiment : Experiment
    instance : int
        Scenario instance index.
    controller : str
        Controller label.
    keep_result : bool
        Also return the :class:`~qpformation.SimResult` (None if the run failed).

    Examples
    --------
    >>> from qpformation.experiment import parse_experiment, run_one
    >>> experiment = parse_experiment('''
    ... [experiment]
    ... name = "short"
    ... seed = 1
    ... [scenario]
    ... builtin = "paper_line"
    ... duration = 2.0
    ... [[controllers]]
    ... name = "closed-form"
    ... ''')
    >>> row, result = run_one(experiment, 0, "closed-form")
    >>> row["controller"], row["status"], row["max_g"] < 0
    ('closed-form', 'ok', True)
    """
    spec = experiment.controller(controller)
    row, scenario = start_instance(experiment, spec, instance)
    if scenario is None:
        return row, None
    result: SimResult | None = None
    try:
        result = simulate(scenario, spec.make(), seed=experiment.seed_of(instance))
        row.update(metrics.summary(result))
    except Exception as exc:  # noqa: BLE001 - a failed run is a row, not a crash
        _failed(row, exc)
        result = None
    return row, (result if keep_result else None)


def run_chunk(experiment: Experiment, controller: str, instances: Sequence[int],
              keep_result: bool = False
              ) -> list[tuple[int, dict[str, Any], SimResult | None]]:
    """Simulate several instances of one controller as one batch (:func:`simulate_batch`).

    Returns ``(instance, row, result)`` per instance, in order: the same rows as
    :func:`run_one` (all but the wall-clock columns). Only each run's summary is kept
    unless ``keep_result``. If the batch fails (one run's error stops the batch), the
    chunk is run again one instance at a time, so that the failure is that run's row.
    """
    spec = experiment.controller(controller)
    started = [start_instance(experiment, spec, k) for k in instances]
    rows = [row for row, _ in started]
    live = [j for j, (_, sc) in enumerate(started) if sc is not None]   # the others failed
    scenarios = [sc for _, sc in started if sc is not None]
    kept: dict[int, SimResult] = {}
    try:
        if live:
            for j, result in simulate_batch_iter(
                    scenarios, spec.make(),
                    seeds=[experiment.seed_of(instances[j]) for j in live]):
                rows[live[j]].update(metrics.summary(result))
                if keep_result:
                    kept[live[j]] = result
    except Exception:  # noqa: BLE001 - find the run at fault: one at a time
        return [(k, *run_one(experiment, k, controller, keep_result)) for k in instances]
    return [(k, rows[j], kept.get(j)) for j, k in enumerate(instances)]


def run_task(experiment: Experiment, runs: Sequence[Run], keep_result: bool
          ) -> list[tuple[Run, dict[str, Any], SimResult | None]]:
    """The unit of work sent to processes and Dask workers.

    One run, or a chunk of runs of one controller simulated as one batch.
    """
    if len(runs) == 1:
        row, res = run_one(experiment, runs[0].instance, runs[0].controller, keep_result)
        return [(runs[0], row, res)]
    out = run_chunk(experiment, runs[0].controller, [r.instance for r in runs], keep_result)
    return [(run, row, res) for run, (_, row, res) in zip(runs, out)]
