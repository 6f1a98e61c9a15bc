"""Running experiments: every controller on its scenario instances, nothing lost.

:func:`compare` plans one run per (scenario instance, controller), every instance
of the sweep or, for a controller with ``instances = N``, the first ``N``; runs them
serially, in local worker processes (``jobs``) or as tasks on a Dask distributed
cluster (``scheduler``), and writes each finished run at once into ``DIR/runs/``
(one JSON row per run, plus its trajectories for single-instance experiments),
each file written under a temporary name and ``os.replace``d into place, so a
killed sweep never leaves a half-written run. ``resume=True`` skips the runs whose
file is there and re-runs none twice. At the end it assembles

- ``runs.csv``: one row per run (experiment, instance, seed, controller, status,
  error, every metric of :func:`qpformation.metrics.summary`; per-edge and
  per-robot columns are the union over the runs, empty where absent);
- ``summary.csv`` and ``summary.md``: per controller, the mean, median and worst of
  each team-wide metric over the successful runs, with how many runs entered the
  unsafe region and the worst constraint value (:mod:`.summary`);
- the figures (:mod:`.figures`) and ``report.html`` (:mod:`.report`);
- ``experiment.json``: the experiment's fingerprint, whether the comparison
  finished, the files written and the provenance of the results (versions,
  platform, git commit, command line).

A folder is never emptied: :func:`compare` refuses one that holds anything but
this experiment's results (see its documentation for what ``resume`` and
``force`` do), and checks everything before it writes the first file.

Serial, local-parallel and Dask runs of one experiment give identical rows but for
the ``control_time_*`` columns, which are wall-clock timings of the controller.

Any single run can be re-run alone:
``qpformation run EXPERIMENT.toml --controller LABEL --instance K`` (its seed is
derived from the experiment's seed and ``K`` only).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import re
import shlex
import signal
import socket
import sys
import time
from collections.abc import Generator, Iterator, Mapping, Sequence
from concurrent.futures import (
    FIRST_COMPLETED,
    Future,
    ProcessPoolExecutor,
    ThreadPoolExecutor,
    wait,
)
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: locks by process id alone
    fcntl = None  # type: ignore[assignment]

from .. import metrics
from .._io import atomic_write, is_temporary
from .._validate import checked_arguments, flag
from ..errors import (
    ClusterError,
    ExperimentError,
    InvalidInputError,
    InvalidTypeError,
    OutputFolderError,
    QPFormationError,
    ResultFileError,
)
from ..model.scenario import Scenario
from ..sim.batch import simulate_batch_iter
from ..sim.result import SimResult
from ..sim.run import simulate
from .build import Experiment, load_experiment
from .figures import comparison_figures, run_figures, safe_name, worst_run_figure
from .provenance import provenance
from .report import write_report
from .spec import shipped_experiments
from .summary import ID_COLUMNS, describe, runs_frame, summarise, summary_markdown, worst_runs

__all__ = [
    "DEFAULT_BATCH",
    "JOBS_PER_CORE",
    "CONNECT_TIMEOUT",
    "LOCK",
    "PREFLIGHT_SAMPLE",
    "CompareResult",
    "FolderState",
    "Interrupted",
    "Run",
    "RunOutput",
    "compare",
    "inspect_folder",
    "plan",
    "preflight",
    "preflight_instances",
    "read_runs",
    "replay_command",
    "resume_command",
    "chunks",
    "run_chunk",
    "run_folder",
    "run_one",
    "run_single",
]

_RUN_FORMAT = "qpformation-run"


# --------------------------------------------------------------------------- one run

@dataclass(frozen=True)
class Run:
    """One planned run: a scenario instance and a controller.

    Attributes
    ----------
    instance : int
        Scenario instance index.
    controller : str
        Controller label.
    index : int
        Position of the controller in the experiment (file names, ordering).
    """

    instance: int
    controller: str
    index: int

    @property
    def run_id(self) -> str:
        """File stem of the run in ``DIR/runs``."""
        return f"{self.instance:05d}-{self.index:02d}-{safe_name(self.controller)}"


def plan(experiment: Experiment) -> list[Run]:
    """Every run of ``experiment``, instance-major, controllers in file order.

    A controller with ``instances = N``
    (:attr:`~qpformation.experiment.spec.ControllerSpec.instances`) has runs on
    instances ``0 .. N - 1`` only.
    """
    return [Run(k, c.label, j) for k in range(experiment.instances)
            for j, c in enumerate(experiment.controllers) if k < c.instances]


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


def _start(experiment: Experiment, spec: Any, instance: int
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
    """
    spec = experiment.controller(controller)
    row, scenario = _start(experiment, spec, instance)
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
    started = [_start(experiment, spec, k) for k in instances]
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


def _task(experiment: Experiment, runs: Sequence[Run], keep_result: bool
          ) -> list[tuple[Run, dict[str, Any], SimResult | None]]:
    """The unit of work sent to processes and Dask workers.

    One run, or a chunk of runs of one controller simulated as one batch.
    """
    if len(runs) == 1:
        row, res = run_one(experiment, runs[0].instance, runs[0].controller, keep_result)
        return [(runs[0], row, res)]
    out = run_chunk(experiment, runs[0].controller, [r.instance for r in runs], keep_result)
    return [(run, row, res) for run, (_, row, res) in zip(runs, out)]


def chunks(todo: Sequence[Run], batch_size: int | None, jobs: int) -> list[list[Run]]:
    """The runs grouped into work units: chunks of one controller's instances.

    ``batch_size`` instances per chunk (``None``: enough chunks to keep ``jobs``
    workers busy, at most :data:`DEFAULT_BATCH` instances each; ``1``: every run alone).
    """
    by_controller: dict[str, list[Run]] = {}
    for r in todo:
        by_controller.setdefault(r.controller, []).append(r)
    out: list[list[Run]] = []
    for runs in by_controller.values():
        size = batch_size
        if size is None:
            size = max(1, min(DEFAULT_BATCH, -(-len(runs) // (4 * max(jobs, 1)))))
        out += [runs[i:i + size] for i in range(0, len(runs), size)]
    return out


#: Most instances in one chunk when ``compare`` chooses the batch size.
DEFAULT_BATCH = 250

#: Most local worker processes per core ``compare`` starts (``jobs``).
JOBS_PER_CORE = 4


# --------------------------------------------------------------------------- files

def _save_result(result: SimResult, path: Path) -> None:
    """:meth:`SimResult.save` under a temporary name, then ``os.replace``."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        result.save(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _write_run(runs_dir: Path, run: Run, fingerprint: str, row: Mapping[str, Any],
               result: SimResult | None) -> None:
    doc: dict[str, Any] = {"format": _RUN_FORMAT, "fingerprint": fingerprint,
                           "run_id": run.run_id, "row": dict(row)}
    if result is not None:                       # first the trajectories, then the row
        _save_result(result, runs_dir / f"{run.run_id}.npz")
        doc["result"] = f"{run.run_id}.npz"
    atomic_write(runs_dir / f"{run.run_id}.json",
                  lambda fh: json.dump(doc, fh, allow_nan=True, default=_json_default))


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON-able: {obj!r}")


def _read_run(path: Path, fingerprint: str) -> dict[str, Any] | None:
    """The row of a run file, or None if it is not a finished run of this experiment.

    A file that does not parse, names another experiment or another run, holds a
    row that is not one ``compare`` writes (:func:`_is_row`), or names a result file
    (the trajectories of a single-instance experiment) that is missing or does not
    load is not a finished run: ``resume`` runs it again and replaces its files.
    """
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("format") != _RUN_FORMAT \
            or doc.get("fingerprint") != fingerprint or doc.get("run_id") != path.stem:
        return None
    row = doc.get("row")
    if not _is_row(row, path.stem):
        return None
    if "result" in doc:
        if doc["result"] != f"{path.stem}.npz":
            return None
        try:
            SimResult.load(path.with_name(doc["result"]))
        except QPFormationError:
            return None
    return row


#: The type of each identifying column of a row (``robots``: None if not built).
_ID_TYPES: dict[str, tuple[type, ...]] = {
    "experiment": (str,), "instance": (int,), "seed": (int,), "controller": (str,),
    "controller_name": (str,), "scenario": (str,), "robots": (int, type(None)),
    "status": (str,), "error": (str,), "warnings": (str,)}


def _is_row(row: Any, run_id: str) -> bool:
    """Whether ``row`` is a row ``compare`` writes for the run ``run_id``.

    Every identifying column is there with its type, the instance and controller are
    the file's, the status is ``ok`` or ``error``, and every other column is a metric
    (:func:`~qpformation.experiment.summary.describe`) holding a number.
    """
    if not isinstance(row, dict) or any(
            k not in row or type(row[k]) not in t for k, t in _ID_TYPES.items()):
        return False
    if row["status"] not in ("ok", "error") or f"{row['instance']:05d}" != run_id[:5] \
            or run_id[9:] != safe_name(row["controller"]):
        return False
    for k, value in row.items():
        if k in _ID_TYPES:
            continue
        try:
            describe(k)
        except KeyError:
            return False
        if type(value) not in (int, float):
            return False
    return True


def read_runs(out: str | Path) -> pd.DataFrame:
    """``runs.csv`` of a compare folder as a DataFrame.

    Raises
    ------
    ResultFileError
        The file is missing, unreadable, or not a table of runs (naming the file).
    """
    path = Path(out) / "runs.csv"
    try:
        runs = pd.read_csv(path, keep_default_na=False, na_values=["", "nan", "NaN"],
                           dtype={"error": str, "warnings": str})
    except FileNotFoundError:
        raise ResultFileError(f"{path}: no such file", str(path)) from None
    except (OSError, ValueError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        raise ResultFileError(f"{path}: not a table of runs ({_one_line(exc)})",
                              str(path)) from None
    missing = [c for c in ID_COLUMNS if c not in runs.columns]
    if missing:
        raise ResultFileError(f"{path}: not a table of runs (no column {missing[0]!r})",
                              str(path))
    return runs


# --------------------------------------------------------------------------- output folders

_COMPARE_FORMAT = "qpformation-compare"
_TABLES = ("experiment.json", "experiment.toml", "runs.csv", "summary.csv", "summary.md",
           "report.html")
_FIGURE = re.compile(r"(fig7_y|constraints|modes|distributions|fig6_snapshots_[A-Za-z0-9_.+-]+"
                     r"|worst_[A-Za-z0-9_.+-]+)\.png")
#: The file a running ``compare`` holds in its folder (an ``flock``; its process id inside).
LOCK = ".compare.lock"
_RUN_FILE = re.compile(r"\d{5}-\d{2}-[A-Za-z0-9_.+-]+\.(json|npz)")


@dataclass(frozen=True)
class FolderState:
    """What a ``compare`` output folder holds (read without changing anything).

    Attributes
    ----------
    path : Path
        The folder.
    exists : bool
        Whether it exists (as a folder).
    results : tuple of str
        Its entries that ``compare`` writes (tables, figures, ``runs/``).
    foreign : tuple of str
        Its entries that ``compare`` does not write (relative paths).
    experiment : str or None
        Name of the experiment whose results it holds (``experiment.json``).
    fingerprint : str or None
        That experiment's fingerprint (:meth:`Experiment.fingerprint`).
    complete : bool
        Whether that experiment finished there: every file it listed is present.
    run_ids : frozenset of str
        Run files there that are finished runs of that experiment.
    """

    path: Path
    exists: bool
    results: tuple[str, ...] = ()
    foreign: tuple[str, ...] = ()
    experiment: str | None = None
    fingerprint: str | None = None
    complete: bool = False
    run_ids: frozenset[str] = frozenset()


def _read_meta(path: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) and "fingerprint" in doc else None


def inspect_folder(out: str | Path) -> FolderState:
    """Classify the entries of ``out`` into results of ``compare`` and other files.

    Parameters
    ----------
    out : str or Path
        A folder (it need not exist).

    Returns
    -------
    FolderState
    """
    out = Path(out)
    if not out.is_dir():
        return FolderState(out, False)
    results: list[str] = []
    foreign: list[str] = []
    for p in sorted(out.iterdir()):
        name = p.name
        if name == "runs" and p.is_dir():
            results.append(name)
            for q in sorted(p.iterdir()):
                if not (q.is_file() and (_RUN_FILE.fullmatch(q.name) or is_temporary(q.name))):
                    foreign.append(f"runs/{q.name}")
        elif p.is_file() and (name in _TABLES or name == LOCK or _FIGURE.fullmatch(name)
                              or is_temporary(name)):
            results.append(name)
        else:
            foreign.append(name)
    meta = _read_meta(out / "experiment.json")
    if meta is None:               # a damaged experiment.json stays a result: --force moves it
        if all(is_temporary(n) or n == LOCK or (n == "runs" and not any((out / n).iterdir()))
               for n in results):
            results = []  # what a start killed before its first file leaves: nothing to keep
        return FolderState(out, True, tuple(results), tuple(foreign))
    fp = str(meta["fingerprint"])
    run_ids = frozenset(p.stem for p in (out / "runs").glob("*.json")
                        if _read_run(p, fp) is not None) if (out / "runs").is_dir() else frozenset()
    listed, n_runs = meta.get("files"), meta.get("runs")
    complete = meta.get("complete") is True and isinstance(listed, list) \
        and all((out / str(f)).is_file() for f in listed) \
        and isinstance(n_runs, int) and len(run_ids) >= n_runs
    return FolderState(out, True, tuple(results), tuple(foreign), str(meta.get("experiment")),
                       fp, complete, run_ids)


def _aside_path(out: Path) -> Path:
    base = out.resolve()
    k = 1
    while (base.parent / f"{base.name}.old-{k}").exists():
        k += 1
    return base.parent / f"{base.name}.old-{k}"


def _decide(state: FolderState, experiment: Experiment, n_runs: int, resume: bool,
            force: bool) -> str:
    """``"fresh"``, ``"resume"``, ``"up-to-date"`` or ``"force"``; refuse with one line."""
    out = state.path
    if resume and force:
        raise InvalidInputError("--resume and --force exclude each other: --resume keeps the "
                                "runs there, --force moves them aside")
    if not state.exists or not (state.results or state.foreign):
        return "fresh"
    if state.foreign:
        shown = ", ".join(state.foreign[:3]) + (", ..." if len(state.foreign) > 3 else "")
        raise OutputFolderError(
            f"--out {out}: holds files that are not results of qpformation compare ({shown}); "
            "nothing was changed; --resume and --force never touch such a folder: choose a new "
            "or empty one")
    fp = experiment.fingerprint()
    if state.fingerprint == fp:
        if force:
            return "force"
        if resume:
            return "resume"
        if state.complete:
            return "up-to-date"
        raise OutputFolderError(
            f"--out {out}: holds {len(state.run_ids)} of {n_runs} runs of experiment "
            f"{experiment.name!r} (unfinished); nothing was changed; --resume runs the other "
            f"{n_runs - len(state.run_ids)} and keeps these, --force moves them to "
            f"{_aside_path(out)} and starts over")
    if force:
        return "force"
    what = (f"experiment {state.experiment!r}, fingerprint {state.fingerprint!r}; this one "
            f"{fp!r}" if state.fingerprint else "its experiment.json is damaged"
            if (out / "experiment.json").exists() else "no experiment.json")
    raise OutputFolderError(
        f"--out {out}: holds runs of another experiment definition ({what}); nothing was "
        f"changed; --force moves them to {_aside_path(out)} and starts over, or choose "
        "another --out")


def _check_writable(out: Path, force: bool) -> None:
    """Refuse an output folder this process cannot create or write (touches nothing)."""
    if out.exists() and not out.is_dir():
        raise InvalidInputError(f"--out {out}: cannot write there (it is a file)")
    p = out
    while not p.exists():
        p = p.parent
    if not p.is_dir():
        raise InvalidInputError(f"--out {out}: cannot write there ({p} is a file)")
    need = [p] + ([out.resolve().parent] if force and out.exists() else [])
    for q in need:
        if not os.access(q, os.W_OK | os.X_OK):
            raise InvalidInputError(f"--out {out}: cannot write there ({q}: permission denied)")


def _move_aside(state: FolderState) -> Path:
    """Move every result entry of ``state.path`` (not its lock) into a new sibling folder."""
    aside = _aside_path(state.path)
    aside.mkdir()
    for name in state.results:
        if name != LOCK:
            os.rename(state.path / name, aside / name)
    return aside


def _write_meta(out: Path, experiment: Experiment, n_runs: int, complete: bool,
                files: Sequence[Path] = ()) -> None:
    meta = {"format": _COMPARE_FORMAT, "experiment": experiment.name,
            "source": experiment.source, "fingerprint": experiment.fingerprint(),
            "seed": experiment.seed, "instances": experiment.instances,
            "controllers": [c.label for c in experiment.controllers], "runs": n_runs,
            "complete": complete,
            "files": sorted(str(p.relative_to(out)) for p in files),
            "provenance": provenance()}
    atomic_write(out / "experiment.json", lambda fh: json.dump(meta, fh, indent=2))


# --------------------------------------------------------------------------- executing

class Interrupted(KeyboardInterrupt):
    """A comparison stopped by Ctrl-C (or any ``KeyboardInterrupt``); finished runs are kept.

    Attributes
    ----------
    saved : int
        Finished runs in the output folder.
    total : int
        Runs of the experiment.
    out : Path
        The output folder.
    """

    def __init__(self, saved: int, total: int, out: Path):
        super().__init__(f"interrupted: {saved} of {total} runs saved; rerun with --resume")
        self.saved = saved
        self.total = total
        self.out = out


@dataclass
class CompareResult:
    """What :func:`compare` did.

    Attributes
    ----------
    out : Path
        The output folder.
    runs : DataFrame
        ``runs.csv``.
    summary : DataFrame
        ``summary.csv``.
    ran, skipped : int
        Runs executed now, and runs found done (``resume``, or an up-to-date folder).
    wall_time : float
        Wall time of the runs [s].
    files : list of Path
        Files written (tables, figures, report); empty when up to date.
    up_to_date : bool
        The folder already held every result of this experiment: nothing was written.
    moved_to : Path or None
        Where ``force`` moved the folder's previous results.
    """

    out: Path
    runs: pd.DataFrame
    summary: pd.DataFrame
    ran: int
    skipped: int
    wall_time: float
    files: list[Path] = field(default_factory=list)
    up_to_date: bool = False
    moved_to: Path | None = None


def _ignore_sigint() -> None:
    """Worker initialiser: Ctrl-C is the parent's to handle (no traceback per worker)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _execute(experiment: Experiment, units: Sequence[Sequence[Run]], keep: bool, jobs: int,
             client: Any, address: str | None = None
             ) -> Generator[tuple[Run, dict[str, Any], SimResult | None], None, None]:
    """Yield finished runs as their work units finish; on an early exit, stop every worker."""
    if client is not None:
        yield from _execute_dask(experiment, units, keep, client, str(address))
        return
    if jobs <= 1 or len(units) <= 1:
        for unit in units:
            yield from _task(experiment, unit, keep)
        return
    yield from _pool_rounds(experiment, units, keep, jobs)


def _pool_rounds(experiment: Experiment, units: Sequence[Sequence[Run]], keep: bool,
                 jobs: int) -> Iterator[tuple[Run, dict[str, Any], SimResult | None]]:
    """Work units in worker processes, surviving the death of a worker.

    A dead worker breaks the pool: the units it left unfinished are run again, one run
    at a time, in a fresh pool; a run whose worker dies a second time is run in a
    process of its own, and if that dies too it becomes a failed row that says so.
    """
    queue = [list(u) for u in units]
    for attempt in range(3):
        if not queue:
            return
        if attempt == 2:                        # each left-over run alone: find the culprit
            for unit in queue:
                yield from _isolated(experiment, unit, keep)
            return
        left = yield from _one_pool(experiment, queue, keep, jobs)
        queue = [[r] for unit in left for r in unit]         # again, run by run


def _one_pool(experiment: Experiment, queue: Sequence[list[Run]], keep: bool, jobs: int
              ) -> Generator[tuple[Run, dict[str, Any], SimResult | None], None, list[list[Run]]]:
    """Run ``queue`` in one pool; return the units a dead worker left unfinished."""
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(queue)), initializer=_ignore_sigint)
    finished = False
    left: list[list[Run]] = []
    try:
        futs: dict[Future[Any], list[Run]] = {pool.submit(_task, experiment, u, keep): u
                                              for u in queue}
        pending = set(futs)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                try:
                    out = fut.result()
                except BrokenProcessPool:
                    left.append(futs[fut])
                    continue
                yield from out
        finished = True
    finally:
        if not finished:  # interrupted: the runs in flight are dropped, the saved ones kept
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.terminate()
        pool.shutdown(wait=True, cancel_futures=True)
    return left


def _isolated(experiment: Experiment, unit: list[Run], keep: bool
              ) -> Iterator[tuple[Run, dict[str, Any], SimResult | None]]:
    """One unit in a process of its own; a failed row for each run if that process dies."""
    pool = ProcessPoolExecutor(max_workers=1, initializer=_ignore_sigint)
    try:
        out = pool.submit(_task, experiment, unit, keep).result()
    except BrokenProcessPool:
        for run in unit:
            yield run, *_worker_died(experiment, run, "the worker process died (3 times) "
                                                      "while simulating this run")
        return
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    yield from out


#: Time [s] a Dask scheduler has to answer (the first contact, and closing the client).
CONNECT_TIMEOUT = 5.0


def _one_line(exc: BaseException) -> str:
    """``"Type: message"`` of ``exc`` on one line, at most 200 characters."""
    text = " ".join(f"{type(exc).__name__}: {exc}".split())
    return text if len(text) <= 200 else text[:197] + "..."


def _refused(address: str) -> str | None:
    """Why nothing listens at a TCP ``address`` (refused, unknown host, no answer), or None.

    One plain connection, so that a port where nothing listens fails at once (Dask's
    own connection retries until its timeout).
    """
    import distributed.comm.addressing as addressing

    try:
        scheme, location = addressing.parse_address(address)
        if scheme != "tcp":
            return None
        host, port = addressing.parse_host_port(location)
    except (ValueError, TypeError):
        return None
    try:
        socket.create_connection((host, port), timeout=CONNECT_TIMEOUT).close()
    except OSError as exc:
        return _one_line(exc)
    return None


def _probe(address: str) -> str | None:
    """Why the scheduler at ``address`` cannot be used, or None if it answered as Dask does.

    One connection and handshake, in a thread of its own (``compare`` may be called
    from a running event loop, a notebook's), within :data:`CONNECT_TIMEOUT`.
    """
    import distributed.comm

    async def handshake() -> None:
        comm = await asyncio.wait_for(distributed.comm.connect(address, timeout=CONNECT_TIMEOUT),
                                      CONNECT_TIMEOUT + 1)
        await comm.close()

    with ThreadPoolExecutor(1) as pool:
        try:
            pool.submit(asyncio.run, handshake()).result()
        except Exception as exc:  # noqa: BLE001 - whatever answers there, it is no scheduler
            if isinstance(exc, (OSError, TimeoutError)):
                return _one_line(exc)
            return f"no Dask scheduler answered: {_one_line(exc)}"
    return None


def _connect(address: str) -> Any:
    """A Dask client of the scheduler at ``address`` (checked before any file is written).

    Raises
    ------
    InvalidInputError
        Naming the address: not an address, nothing answers within
        :data:`CONNECT_TIMEOUT`, or what answers is not a Dask scheduler.
    """
    try:
        from distributed import Client
    except ImportError:
        raise InvalidInputError("--scheduler needs Dask distributed: pip install "
                                "'qpformation[cluster]'") from None
    if not isinstance(address, str) or not re.fullmatch(r"[a-z]+://\S+|[\w.-]+:\d+", address):
        raise InvalidInputError(f"--scheduler {address!r}: not a scheduler address; give "
                                "one like tcp://HOST:8786")
    reason = _refused(address) or _probe(address)
    if reason is None:
        try:
            return Client(address, set_as_default=False, timeout=CONNECT_TIMEOUT)
        except Exception as exc:  # noqa: BLE001 - any failure to connect is this one error
            reason = _one_line(exc)
    raise InvalidInputError(f"--scheduler {address}: cannot connect ({reason}); start a Dask "
                            "scheduler there, or drop --scheduler to run here")


def _close(client: Any) -> None:
    """Close a Dask client, quietly and within :data:`CONNECT_TIMEOUT` if its scheduler is gone."""
    with _quiet_dask():
        try:
            client.close(timeout=CONNECT_TIMEOUT)
        except Exception:  # noqa: BLE001 - a client of a lost scheduler may not close cleanly
            pass


@contextlib.contextmanager
def _quiet_dask() -> Iterator[None]:
    """Silence Dask's own log records (its reconnection attempts) while a lost client closes.

    :class:`~qpformation.ClusterError` says what happened, in one line.
    """
    loggers = [logging.getLogger(n) for n in ("distributed", "distributed.client",
                                              "distributed.utils", "distributed.core",
                                              "distributed.comm", "distributed.batched")]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.CRITICAL + 1)
    try:
        yield
    finally:
        for lg, level in zip(loggers, levels):
            lg.setLevel(level)


class _ClusterFailure(Exception):
    """Why the Dask cluster cannot finish the comparison (private; see ClusterError)."""


def _scheduler_lost(client: Any, exc: BaseException) -> bool:
    """Whether ``exc``, raised by a task's future, means the scheduler is gone."""
    import distributed.comm.core

    return client.status != "running" or isinstance(
        exc, (distributed.comm.core.CommClosedError, OSError, TimeoutError)) \
        or getattr(exc, "reason", None) == "scheduler-connection-lost"


def _task_failure(address: str, exc: BaseException) -> str:
    """What to say of a task the cluster at ``address`` failed (not a lost scheduler)."""
    hint = ("; is qpformation installed on its workers?"
            if isinstance(exc, (ImportError, AttributeError)) else "")
    return f"the Dask cluster at {address} failed a task ({_one_line(exc)}{hint})"


def _execute_dask(experiment: Experiment, units: Sequence[Sequence[Run]], keep: bool,
                  client: Any, address: str
                  ) -> Iterator[tuple[Run, dict[str, Any], SimResult | None]]:
    """Work units as tasks on a Dask cluster, yielded as they finish.

    A unit whose worker died too often (``KilledWorker``) is run again run by run; a
    run that kills its worker alone is a failed row that says so. A scheduler that
    goes away, or a task the cluster cannot run, ends the loop (``_ClusterFailure``).
    """
    from distributed import KilledWorker, as_completed

    fp = experiment.fingerprint()
    pending: dict[str, tuple[Any, list[Run]]] = {}          # by task key: future, unit

    def submit(unit: Sequence[Run]) -> Any:
        # the experiment goes with every task (a few kB of plain data): scattered once,
        # its only copy would die with a worker, and every task waiting on it with it
        fut = client.submit(_task, experiment, list(unit), keep, pure=False,
                            key=f"qpformation-{fp}-{unit[0].run_id}-{len(unit)}")
        pending[fut.key] = (fut, list(unit))
        return fut

    try:
        futs = [submit(u) for u in units]
        with client.as_current():
            done = as_completed(futs)
    except Exception as exc:  # noqa: BLE001 - the scheduler went before the first task
        raise _ClusterFailure(f"lost the Dask scheduler {address} before the first run "
                              f"({type(exc).__name__})") from None
    finished = False
    try:
        for fut in done:
            unit = pending.pop(fut.key)[1]
            try:
                out = fut.result()
            except KilledWorker:
                if len(unit) > 1:                       # find the run at fault: one at a time
                    for run in unit:
                        done.add(submit([run]))
                    continue
                out = [(run, *_worker_died(experiment, run, "the Dask worker died while "
                                           "simulating this run, on every retry"))
                       for run in unit]
            except Exception as exc:  # noqa: BLE001 - named below, in one line
                if _scheduler_lost(client, exc):
                    raise _ClusterFailure(f"lost the Dask scheduler {address} mid-run "
                                          f"({type(exc).__name__})") from None
                raise _ClusterFailure(_task_failure(address, exc)) from None
            yield from out
        finished = True
    finally:
        if not finished and client.status == "running":
            with contextlib.suppress(Exception):
                client.cancel([f for f, _ in pending.values()])


def _worker_died(experiment: Experiment, run: Run, why: str
                 ) -> tuple[dict[str, Any], SimResult | None]:
    """The failed row of a run whose worker process died while simulating it."""
    row, _ = _start(experiment, experiment.controller(run.controller), run.instance)
    row.update(status="error", error=why)
    return row, None


def _done_rows(out: Path, experiment: Experiment) -> dict[str, dict[str, Any]]:
    """The finished runs in ``out/runs`` by run id; remove leftover temporary files."""
    fp = experiment.fingerprint()
    runs_dir = out / "runs"
    done: dict[str, dict[str, Any]] = {}
    for path in runs_dir.glob("*.json"):
        row = _read_run(path, fp)
        if row is not None:
            done[path.stem] = row
    for tmp in runs_dir.glob(".*.tmp"):
        tmp.unlink(missing_ok=True)
    return done


#: Scenario instances :func:`preflight` builds: every instance of a sweep of at most
#: this many; of a larger one, the first half of this many and as many more drawn at
#: random from the rest (from the experiment's seed: the same ones every time).
PREFLIGHT_SAMPLE = 64


def preflight_instances(experiment: Experiment) -> list[int]:
    """The scenario instances :func:`preflight` builds (:data:`PREFLIGHT_SAMPLE`), in order."""
    n = experiment.instances
    if n <= PREFLIGHT_SAMPLE:
        return list(range(n))
    first = PREFLIGHT_SAMPLE // 2
    rng = np.random.default_rng(np.random.SeedSequence(experiment.seed))
    drawn = rng.choice(n - first, size=PREFLIGHT_SAMPLE - first, replace=False) + first
    return list(range(first)) + sorted(int(k) for k in drawn)


def preflight(experiment: Experiment) -> None:
    """Check what can fail before a run starts, in a time that does not grow with the sweep.

    Every controller can be made (its QP backend and solver are installed), and the
    scenario instances of :func:`preflight_instances` build: all of a sweep of up to
    :data:`PREFLIGHT_SAMPLE` instances, a sample of a larger one. An instance outside
    the sample that cannot be built is a failed run (its row says why), not a crash.

    Raises
    ------
    ExperimentError
        Naming the file and the key (an instance, a controller) at fault.
    """
    for j, spec in enumerate(experiment.controllers):
        try:
            spec.make()
        except QPFormationError as exc:
            raise ExperimentError(f"{experiment.source}: controllers[{j}] ({spec.label}): "
                                  f"{exc}") from None
    for k in preflight_instances(experiment):
        experiment.scenario(k)


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _lock_holder(out: Path) -> int | None:
    """The process id of the living ``compare`` holding ``out``'s lock (0: unknown), or None.

    The holder keeps an exclusive ``flock`` on the lock file for as long as it runs;
    the system drops it when the process ends, however it ends, so a lock file left
    by a killed process is not held. Where ``flock`` does not exist, a lock is held
    if the process id it holds is alive. Reads only.
    """
    try:
        fd = os.open(out / LOCK, os.O_RDONLY)
    except OSError:
        return None
    try:
        try:
            pid = int(os.read(fd, 32).decode(errors="replace").strip() or "0")
        except ValueError:
            pid = 0
        except OSError:        # not a file (a folder of that name): no lock, and foreign
            return None
        if fcntl is None:  # pragma: no cover - systems without flock
            return pid if pid and pid != os.getpid() and _pid_alive(pid) else None
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except OSError:
            return pid
        return None
    finally:
        os.close(fd)


def check_lock(out: Path) -> None:
    """Refuse a folder another living ``compare`` is writing (a stale lock is ignored)."""
    pid = _lock_holder(out)
    if pid is not None:
        raise OutputFolderError(f"{out}: another compare (process {pid or '?'}) is writing "
                                "this folder; wait for it to finish, or give another --out")


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    """Hold ``out``'s lock for the duration: an exclusive ``flock`` on ``out/.compare.lock``.

    A lock file nobody holds (left by a killed process) is taken over. The file holds
    this process's id, for the messages of the others; it is removed on the way out.

    Raises
    ------
    OutputFolderError
        Another living ``compare`` holds it.
    """
    lock = out / LOCK
    if fcntl is None:  # pragma: no cover - systems without flock: a file made exclusively
        check_lock(out)
        lock.unlink(missing_ok=True)
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    else:
        for _ in range(10):
            fd = os.open(lock, os.O_CREAT | os.O_RDWR, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                check_lock(out)  # names the holder (it raises while the holder lives)
                continue
            try:
                same = os.stat(lock).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:                     # not a file its last holder removed meanwhile
                break
            os.close(fd)
        else:
            raise OutputFolderError(f"{out}: cannot take the folder's lock {lock}; another "
                                    "compare is starting or ending there: try again")
    _held.add(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        yield
    finally:
        _held.discard(fd)
        lock.unlink(missing_ok=True)
        os.close(fd)


#: File descriptors of the locks this process holds.
_held: set[int] = set()


def _drop_inherited_locks() -> None:
    """In a forked child (a worker process): close the copies of the parent's lock files.

    A lock is then held by the ``compare`` process alone, and a killed ``compare``
    leaves its folder free even while its workers finish.
    """
    for fd in list(_held):
        with contextlib.suppress(OSError):
            os.close(fd)
    _held.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_drop_inherited_locks)


@checked_arguments
def compare(experiment: Experiment | str | Path, out: str | Path, *, jobs: int | None = None,
            scheduler: str | None = None, resume: bool = False, force: bool = False,
            progress: bool = True, figures: bool = True, report: bool = True,
            batch_size: int | None = None, batch: bool = True) -> CompareResult:
    """Run every controller of ``experiment`` on its scenario instances, losing nothing.

    Each controller runs on every instance of the sweep, or on the first ``N`` if its
    table says ``instances = N`` (:func:`plan`).

    Every check (the experiment, its controllers, the folder, the scheduler) is made
    before any file is touched. What happens to ``out``:

    - new or empty: the comparison runs there;
    - it holds every result of this same experiment (same fingerprint): it is up to
      date; nothing is run or written (``CompareResult.up_to_date``);
    - it holds part of this experiment's runs: ``resume`` runs the others; without
      ``resume`` (or ``force``) it is refused;
    - it holds another experiment's results: refused, unless ``force``;
    - it holds files ``compare`` does not write: always refused.

    ``force`` moves the folder's results into a new sibling folder ``OUT.old-N``
    (nothing is deleted) and starts over.

    Parameters
    ----------
    experiment : Experiment or path
        The experiment (or its TOML file).
    out : str or Path
        Output folder (created).
    jobs : int, optional
        Local worker processes (default ``os.cpu_count()``; 1 runs in this process;
        at most :data:`JOBS_PER_CORE` per core).
    scheduler : str, optional
        Address of a Dask distributed scheduler: the runs go there instead. It must
        answer within :data:`CONNECT_TIMEOUT` [s].
    resume : bool
        Keep the runs already in ``out/runs`` and run only the others.
    force : bool
        Move the folder's previous results aside and run everything.
    progress : bool
        Show a progress bar on stderr (runs done, rate, time left).
    figures, report : bool
        Write the figures and ``report.html``.
    batch_size : int, optional
        Instances of one controller simulated together as one batch
        (:func:`~qpformation.simulate_batch`; default: chosen from ``jobs`` and the
        number of runs, at most :data:`DEFAULT_BATCH`). Every run's row is written,
        atomically, as its chunk finishes; rows are the same as one run at a time
        (all but the wall-clock columns).
    batch : bool
        False: every run alone (``--no-batch``).

    Returns
    -------
    CompareResult

    Raises
    ------
    OutputFolderError
        ``out`` holds files this call will not replace, or cannot be written (nothing
        was changed); or a write failed mid-run (a full disk): the message says how
        many runs are saved and gives the command that finishes the comparison.
    Interrupted
        A ``KeyboardInterrupt`` during the runs; every finished run is saved.
    ClusterError
        The Dask scheduler was lost mid-run, or its workers cannot run the tasks; every
        run received is saved, the folder is left unfinished and the message gives
        the command that finishes it (:func:`resume_command`).
    """
    if not isinstance(experiment, Experiment):
        experiment = load_experiment(experiment)
    if not isinstance(out, (str, os.PathLike)) or str(out) == "":
        raise InvalidTypeError(f"compare: out must be a folder's path, got {out!r}")
    out = Path(out)
    cores = os.cpu_count() or 1
    if jobs is None:
        jobs = cores
    if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
        raise InvalidInputError(f"jobs must be a positive integer, got {jobs!r}")
    if jobs > JOBS_PER_CORE * cores:
        raise InvalidInputError(f"jobs = {jobs}: more worker processes than {JOBS_PER_CORE} "
                                f"per core ({cores} cores here); each run takes a core: "
                                f"give at most {JOBS_PER_CORE * cores}")
    if batch_size is not None and (isinstance(batch_size, bool) or not isinstance(
            batch_size, int) or batch_size < 1):
        raise InvalidInputError(f"batch_size must be a positive integer, got {batch_size!r}")
    for flag_name, value in (("resume", resume), ("force", force), ("progress", progress),
                             ("figures", figures), ("report", report), ("batch", batch)):
        flag(value, f"compare: {flag_name}")
    if not batch:
        batch_size = 1
    preflight(experiment)
    all_runs = plan(experiment)
    check_lock(out)
    state = inspect_folder(out)
    try:
        action = _decide(state, experiment, len(all_runs), resume, force)
    except OutputFolderError:
        check_lock(out)  # another compare began writing it meanwhile: say that instead
        raise
    _check_writable(out, action == "force")
    if action == "up-to-date":
        return _up_to_date(experiment, out, len(all_runs))
    cluster = (_connect(scheduler), scheduler) if scheduler is not None else None
    try:
        return _compare(experiment, out, all_runs, jobs, cluster, progress, figures, report,
                        batch_size, resume, force)
    finally:
        if cluster is not None:
            _close(cluster[0])


def _up_to_date(experiment: Experiment, out: Path, n_runs: int) -> CompareResult:
    """The result of a folder that holds every result of ``experiment`` (nothing written).

    Raises
    ------
    OutputFolderError
        Its ``runs.csv`` cannot be read; ``--resume`` writes it again from the runs.
    """
    try:
        runs = read_runs(out)
    except ResultFileError as exc:
        raise OutputFolderError(f"--out {out}: holds every run of experiment "
                                f"{experiment.name!r} but its table is damaged ({exc}); "
                                "--resume writes the tables again from the runs, running "
                                "none") from None
    labels = [c.label for c in experiment.controllers]
    return CompareResult(out, runs, summarise(runs, labels), 0, n_runs, 0.0, up_to_date=True)


def _compare(experiment: Experiment, out: Path, all_runs: Sequence[Run], jobs: int,
             cluster: tuple[Any, str] | None, progress: bool, figures: bool, report: bool,
             batch_size: int | None, resume: bool, force: bool) -> CompareResult:
    """:func:`compare` once every check has passed: the first line that writes a file.

    The folder is decided on again once its lock is held: another ``compare`` may
    have written it between the checks and the lock. ``cluster`` is a Dask client and
    its scheduler's address, or None.
    """
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputFolderError(f"--out {out}: cannot write there ({exc.strerror})") from None
    with _locked(out):
        state = inspect_folder(out)
        action = _decide(state, experiment, len(all_runs), resume, force)
        if action == "up-to-date":
            return _up_to_date(experiment, out, len(all_runs))
        moved = _move_aside(state) if action == "force" else None
        return _compare_locked(experiment, out, action, all_runs, jobs, cluster, progress,
                               figures, report, batch_size, moved)


def _compare_locked(experiment: Experiment, out: Path, action: str, all_runs: Sequence[Run],
                    jobs: int, cluster: tuple[Any, str] | None, progress: bool, figures: bool,
                    report: bool, batch_size: int | None, moved: Path | None) -> CompareResult:
    """:func:`_compare` while holding the folder's lock."""
    _write_meta(out, experiment, len(all_runs), complete=False)  # first: the folder is ours
    runs_dir = out / "runs"
    runs_dir.mkdir(exist_ok=True)
    done = _done_rows(out, experiment) if action == "resume" else {}
    atomic_write(out / "experiment.toml", lambda fh: fh.write(experiment.text))
    todo = [r for r in all_runs if r.run_id not in done] if done else list(all_runs)
    keep = not experiment.is_sweep
    fp = experiment.fingerprint()
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(all_runs), initial=len(all_runs) - len(todo), unit="run",
                   desc=experiment.name, file=sys.stderr, dynamic_ncols=True)
    t0 = time.perf_counter()
    ran = 0
    try:
        units = chunks(todo, batch_size, jobs)
        client, address = cluster if cluster is not None else (None, None)
        with contextlib.closing(_execute(experiment, units, keep, jobs, client, address)
                                ) as finished:
            for run, row, res in finished:
                _write_run(runs_dir, run, fp, row, res)
                done[run.run_id] = row
                ran += 1
                if bar is not None:
                    bar.update(1)
    except KeyboardInterrupt:
        raise Interrupted(len(done), len(all_runs), out) from None
    except _ClusterFailure as exc:     # every run received is saved; the folder is unfinished
        command = resume_command(experiment, out)
        raise ClusterError(f"{exc}: {len(done)} of {len(all_runs)} runs are saved in {out}; "
                           f"finish them with: {command}", str(address), len(done),
                           len(all_runs), str(out), command) from None
    except OSError as exc:             # the disk is full, the folder went away, ...
        raise _unwritable(experiment, out, exc, len(done), len(all_runs)) from None
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    try:
        runs, summary, files = _write_tables(experiment, out,
                                             [done[r.run_id] for r in all_runs], figures, report)
    except KeyboardInterrupt:  # every run is saved: --resume writes the tables again
        raise Interrupted(len(done), len(all_runs), out) from None
    except OSError as exc:
        raise _unwritable(experiment, out, exc, len(done), len(all_runs)) from None
    return CompareResult(out, runs, summary, ran, len(all_runs) - len(todo), wall, files,
                         moved_to=moved)


def _unwritable(experiment: Experiment, out: Path, exc: OSError, saved: int, total: int
                ) -> OutputFolderError:
    """The error of a write that failed mid-comparison: what failed, what is kept, what next."""
    what = exc.filename or out
    return OutputFolderError(f"--out {out}: cannot write {what} ({exc.strerror or exc}); "
                             f"{saved} of {total} runs are saved there; once it can be "
                             f"written, finish with: {resume_command(experiment, out)}")


def _write_tables(experiment: Experiment, out: Path, rows: Sequence[Mapping[str, Any]],
                  figures: bool, report: bool) -> tuple[pd.DataFrame, pd.DataFrame, list[Path]]:
    """Write the tables, figures, report and the finished ``experiment.json``.

    Returns ``runs.csv`` and ``summary.csv`` as DataFrames and the files written.
    """
    runs = runs_frame(rows)
    labels = [c.label for c in experiment.controllers]
    summary = summarise(runs, labels)
    files = [out / "runs.csv", out / "summary.csv", out / "summary.md"]
    atomic_write(files[0], lambda fh: runs.to_csv(fh, index=False))
    atomic_write(files[1], lambda fh: summary.to_csv(fh, index=False))
    md = summary_markdown(experiment, runs, summary, labels)
    atomic_write(files[2], lambda fh: fh.write(md))
    fig_files: list[tuple[str, Path]] = []
    worst: dict[str, pd.DataFrame] = worst_runs(runs, labels) if experiment.is_sweep else {}
    if figures:
        results = {} if experiment.is_sweep else _load_results(out, labels)
        fig_files = comparison_figures(results, out, runs, labels, experiment.is_sweep)
        fig_files += _worst_figures(experiment, out, worst)
        files += [p for _, p in fig_files]
    if report:
        commands = {c: [replay_command(experiment, c, int(k)) for k in sub["instance"]]
                    for c, sub in worst.items()}
        files.append(write_report(out / "report.html", experiment, runs, summary, labels,
                                  fig_files, worst=worst, commands=commands))
    _write_meta(out, experiment, len(rows), complete=True,
                files=files + [out / "experiment.toml"])
    return runs, summary, files


def _load_results(out: Path, labels: Sequence[str]) -> dict[str, SimResult]:
    """The stored trajectories of instance 0 by label (those that load)."""
    results = {}
    for j, c in enumerate(labels):
        npz = out / "runs" / f"{Run(0, c, j).run_id}.npz"
        if npz.exists():
            try:
                results[c] = SimResult.load(npz)
            except (InvalidInputError, KeyError, ValueError):
                continue
    return results


def _worst_figures(experiment: Experiment, out: Path, worst: Mapping[str, pd.DataFrame]
                   ) -> list[tuple[str, Path]]:
    """Fig. 6 of each controller's worst run of a sweep, simulated again from its seed."""
    written = []
    for label, rows in worst.items():
        if rows.empty:
            continue
        k = int(rows.iloc[0]["instance"])
        _, res = run_one(experiment, k, label, keep_result=True)
        if res is not None:
            written.append(worst_run_figure(res, out, label, k, replay_command(experiment,
                                                                              label, k)))
    return written


def _target(experiment: Experiment) -> str:
    """How a command names ``experiment``: a shipped one by its name, any other by its file."""
    shipped = shipped_experiments().get(experiment.name)
    if shipped is not None and Path(experiment.source).resolve() == shipped.resolve():
        return experiment.name
    return shlex.quote(experiment.source)


def replay_command(experiment: Experiment, label: str, instance: int) -> str:
    """The command that runs instance ``instance`` of controller ``label`` alone.

    A shipped experiment is named by its name, any other by its file.
    """
    return (f"qpformation run {_target(experiment)} --controller {shlex.quote(label)} "
            f"--instance {instance}")


def resume_command(experiment: Experiment, out: str | Path) -> str:
    """The command that finishes an unfinished comparison of ``experiment`` in ``out``.

    It runs here (add ``--scheduler ADDRESS`` to use a cluster again) and keeps the
    runs already saved (``--resume``).
    """
    return f"qpformation compare {_target(experiment)} --out {shlex.quote(str(out))} --resume"


# --------------------------------------------------------------------------- one run alone

_RUN_FOLDER_FILES = frozenset({"run.json", "result.npz", "fig7_y.png", "fig6_snapshots.png",
                               "modes.png", "constraints.png"})


def run_folder(experiment: Experiment, label: str, instance: int,
               out: str | Path | None = None) -> Path:
    """The folder ``run`` writes one run into, checked before anything is written.

    The default is ``results/run-NAME-LABEL-K``, a name of its own, so a run never
    lands in a ``compare`` folder.

    Parameters
    ----------
    experiment : Experiment
    label : str
        Controller label.
    instance : int
        Scenario instance.
    out : str or Path, optional
        The folder asked for.

    Raises
    ------
    OutputFolderError
        ``out`` is (or is inside) a ``compare`` folder, holds other files, or holds
        another run.
    """
    safe = safe_name(label)
    path = Path(out) if out is not None else Path("results") / (
        f"run-{safe_name(experiment.name)}-{safe}-{instance}")
    _check_writable(path, False)
    for parent in path.resolve().parents:
        if _read_meta(parent / "experiment.json") is not None:
            raise OutputFolderError(f"--out {path}: is inside the compare folder {parent}; run "
                                    "writes one run elsewhere: drop --out (default "
                                    "results/run-...) or choose another folder")
    if not path.is_dir():
        return path
    names = {p.name for p in path.iterdir() if not is_temporary(p.name)}
    if "experiment.json" in names or "runs" in names:
        raise OutputFolderError(f"--out {path}: is a compare folder; run writes one run "
                                "elsewhere: drop --out (default results/run-...) or choose "
                                "another folder")
    other = sorted(names - _RUN_FOLDER_FILES)
    if other:
        raise OutputFolderError(f"--out {path}: holds files run does not write "
                                f"({', '.join(other[:3])}); choose a new or empty folder")
    if "run.json" in names:
        try:
            old = json.loads((path / "run.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            old = {}
        if not isinstance(old, dict):
            old = {}
        same = (old.get("experiment"), old.get("instance"), old.get("controller")) == (
            experiment.name, instance, label)
        if not same:
            raise OutputFolderError(
                f"--out {path}: holds another run ({old.get('experiment')!r}, instance "
                f"{old.get('instance')!r}, {old.get('controller')!r}); choose another folder")
    return path


@dataclass
class RunOutput:
    """What :func:`run_single` did.

    Attributes
    ----------
    row : dict
        The run's ``runs.csv`` row.
    result : SimResult or None
        Its trajectories (None if the run failed).
    out : Path
        The folder written.
    files : list of Path
        Files written.
    """

    row: dict[str, Any]
    result: SimResult | None
    out: Path
    files: list[Path]


def run_single(experiment: Experiment, label: str, instance: int = 0,
               out: str | Path | None = None) -> RunOutput:
    """Simulate one run and write ``run.json``, ``result.npz`` and its figures.

    Parameters
    ----------
    experiment : Experiment
    label : str
        Controller label.
    instance : int
        Scenario instance.
    out : str or Path, optional
        Output folder (:func:`run_folder`; checked before anything is written).
    """
    experiment.seed_of(instance)  # checks the range
    experiment.controller(label)
    experiment.scenario(instance)  # an instance that cannot be built: before any file
    folder = run_folder(experiment, label, instance, out)
    folder.mkdir(parents=True, exist_ok=True)
    row, result = run_one(experiment, instance, label, keep_result=True)
    atomic_write(folder / "run.json",
                 lambda fh: json.dump(row, fh, indent=1, allow_nan=True, default=_json_default))
    files = [folder / "run.json"]
    if result is not None:
        _save_result(result, folder / "result.npz")
        files.append(folder / "result.npz")
        files += [p for _, p in run_figures(result, folder, label)]
    return RunOutput(row, result, folder, files)
