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

import contextlib
import logging
import os
import shlex
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: locks by process id alone
    fcntl = None  # type: ignore[assignment]

from .._io import atomic_write
from .._signals import interrupts_held
from .._validate import checked_arguments, flag, legal_path
from ..errors import (
    ClusterError,
    InvalidInputError,
    InvalidTypeError,
    OutputFolderError,
    ResultFileError,
)
from ..sim.result import SimResult
from .build import Experiment, load_experiment
from .dask_ import ClusterFailure, close_client, connect
from .executors import Interrupted, execute
from .figures import comparison_figures, worst_run_figure
from .files import shipped_experiments
from .folder import (
    check_writable,
    decide,
    inspect_folder,
    move_aside,
    remove_temporary,
    write_meta,
)
from .lock import check_lock, drop_inherited_locks, locked
from .planning import JOBS_PER_CORE, Run, chunks, plan, preflight
from .report import write_report
from .runfiles import read_run, read_runs, write_run
from .runs import run_one
from .summary import runs_frame, summarise, summary_markdown, worst_runs

__all__ = ["CompareResult", "compare", "replay_command", "resume_command"]

log = logging.getLogger(__name__)



# --------------------------------------------------------------------------- one run







# --------------------------------------------------------------------------- files



# --------------------------------------------------------------------------- output folders



# --------------------------------------------------------------------------- executing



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

    Examples
    --------
    >>> import tempfile
    >>> from qpformation.experiment import compare, parse_experiment
    >>> experiment = parse_experiment('''
    ... [experiment]
    ... name = "tiny"
    ... seed = 1
    ... [scenario]
    ... builtin = "paper_line"
    ... duration = 2.0
    ... [[controllers]]
    ... name = "closed-form"
    ... [[controllers]]
    ... name = "qp-exact"
    ... ''')
    >>> folder = tempfile.mkdtemp()
    >>> done = compare(experiment, folder, jobs=1, progress=False, figures=False, report=False)
    >>> sorted(done.runs["controller"])
    ['closed-form', 'qp-exact']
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






def _done_rows(out: Path, experiment: Experiment) -> dict[str, dict[str, Any]]:
    """The finished runs in ``out/runs`` by run id."""
    fp = experiment.fingerprint()
    runs_dir = out / "runs"
    done: dict[str, dict[str, Any]] = {}
    for path in runs_dir.glob("*.json"):
        row = read_run(path, fp)
        if row is not None:
            done[path.stem] = row
    return done






if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=drop_inherited_locks)


@checked_arguments
def compare(experiment: Experiment | str | Path, out: str | Path, *, jobs: int | None = None,
            scheduler: str | None = None, resume: bool = False, force: bool = False,
            progress: bool = True, figures: bool = True, report: bool = True,
            batch_size: int | None = None) -> CompareResult:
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

    Examples
    --------
    >>> import tempfile
    >>> from qpformation.experiment import compare, parse_experiment
    >>> experiment = parse_experiment('''
    ... [experiment]
    ... name = "tiny"
    ... seed = 1
    ... [scenario]
    ... builtin = "paper_line"
    ... duration = 2.0
    ... [[controllers]]
    ... name = "closed-form"
    ... [[controllers]]
    ... name = "qp-exact"
    ... ''')
    >>> folder = tempfile.mkdtemp()
    >>> done = compare(experiment, folder, jobs=1, progress=False, figures=False, report=False)
    >>> done.ran, done.up_to_date
    (2, False)
    >>> compare(experiment, folder, jobs=1, progress=False).up_to_date     # nothing to do
    True
    """
    if not isinstance(experiment, Experiment):
        experiment = load_experiment(experiment)
    if not isinstance(out, (str, os.PathLike)) or str(out) == "":
        raise InvalidTypeError(f"compare: out must be a folder's path, got {out!r}")
    out = legal_path(out, "--out", OutputFolderError)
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
                             ("figures", figures), ("report", report)):
        flag(value, f"compare: {flag_name}")
    preflight(experiment)
    all_runs = plan(experiment)
    check_lock(out)
    state = inspect_folder(out)
    try:
        action = decide(state, experiment, len(all_runs), resume, force)
    except OutputFolderError:
        check_lock(out)  # another compare began writing it meanwhile: say that instead
        raise
    check_writable(out, action == "force")
    if action == "up-to-date":
        return _up_to_date(experiment, out, len(all_runs))
    cluster = (connect(scheduler), scheduler) if scheduler is not None else None
    try:
        return _compare(experiment, out, all_runs, jobs, cluster, progress, figures, report,
                        batch_size, resume, force)
    finally:
        if cluster is not None:
            close_client(cluster[0])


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

    Every write from here on is behind one handler: a write that fails (a full disk, a
    folder made read-only or removed) is an :class:`OutputFolderError`, a Ctrl-C an
    :class:`Interrupted`; both count the runs saved on disk and leave the folder
    unfinished, for ``--resume``.
    """
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputFolderError(f"--out {out}: cannot write there ({exc.strerror})") from None
    try:
        with locked(out):
            state = inspect_folder(out)
            action = decide(state, experiment, len(all_runs), resume, force)
            if action == "up-to-date":
                return _up_to_date(experiment, out, len(all_runs))
            moved = move_aside(state) if action == "force" else None
            return _compare_locked(experiment, out, action, all_runs, jobs, cluster,
                                   progress, figures, report, batch_size, moved)
    except Interrupted:
        raise
    except KeyboardInterrupt:
        raise Interrupted(_saved(out, experiment), len(all_runs), out) from None
    except OSError as exc:             # the disk is full, the folder went away, ...
        raise _unwritable(experiment, out, exc, _saved(out, experiment), len(all_runs)
                          ) from None


def _saved(out: Path, experiment: Experiment) -> int:
    """How many finished runs of ``experiment`` the run files in ``out/runs`` hold now."""
    fp = experiment.fingerprint()
    try:
        return sum(read_run(p, fp) is not None for p in (out / "runs").glob("*.json"))
    except OSError:
        return 0


def _compare_locked(experiment: Experiment, out: Path, action: str, all_runs: Sequence[Run],
                    jobs: int, cluster: tuple[Any, str] | None, progress: bool, figures: bool,
                    report: bool, batch_size: int | None, moved: Path | None) -> CompareResult:
    """:func:`_compare` while holding the folder's lock."""
    write_meta(out, experiment, len(all_runs), complete=False)  # first: the folder is ours
    runs_dir = out / "runs"
    runs_dir.mkdir(exist_ok=True)
    remove_temporary(out)          # what a killed write left: never a result
    done = _done_rows(out, experiment) if action == "resume" else {}
    atomic_write(out / "experiment.toml", lambda fh: fh.write(experiment.text))
    todo = [r for r in all_runs if r.run_id not in done] if done else list(all_runs)
    log.info("%s: %d runs to run, %d already in %s", experiment.name, len(todo),
             len(all_runs) - len(todo), out)
    keep = not experiment.is_sweep
    fp = experiment.fingerprint()
    bar = None
    if progress:
        from tqdm.auto import tqdm

        with interrupts_held():   # its monitor thread starts with Ctrl-C held: never its
            bar = tqdm(total=len(all_runs), initial=len(all_runs) - len(todo), unit="run",
                       desc=experiment.name, file=sys.stderr, dynamic_ncols=True)
    t0 = time.perf_counter()
    ran = 0
    try:
        units = chunks(todo, batch_size, jobs)
        client, address = cluster if cluster is not None else (None, None)
        with contextlib.closing(execute(experiment, units, keep, jobs, client, address)
                                ) as finished:
            for run, row, res in finished:
                write_run(runs_dir, run, fp, row, res)
                log.debug("%s: run %s: %s", experiment.name, run.run_id, row.get("status"))
                done[run.run_id] = row
                ran += 1
                if bar is not None:
                    bar.update(1)
    except ClusterFailure as exc:     # every run received is saved; the folder is unfinished
        command = resume_command(experiment, out)
        saved = _saved(out, experiment)
        raise ClusterError(f"{exc}: {saved} of {len(all_runs)} runs are saved in {out}; "
                           f"finish them with: {command}", str(address), saved,
                           len(all_runs), str(out), command) from None
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    runs, summary, files = _write_tables(experiment, out, all_runs,
                                         [done[r.run_id] for r in all_runs], figures, report)
    log.info("%s: %d runs in %.1f s; wrote %d files in %s", experiment.name, ran, wall,
             len(files), out)
    return CompareResult(out, runs, summary, ran, len(all_runs) - len(todo), wall, files,
                         moved_to=moved)


def missing_run_files(out: Path, experiment: Experiment, all_runs: Sequence[Run]) -> list[str]:
    """The run files of ``all_runs`` that are not in ``out/runs`` now (one listing)."""
    present = set(os.listdir(out / "runs"))
    suffixes = (".json",) if experiment.is_sweep else (".json", ".npz")
    return [f"{r.run_id}{s}" for r in all_runs for s in suffixes
            if f"{r.run_id}{s}" not in present]


def _unwritable(experiment: Experiment, out: Path, exc: OSError, saved: int, total: int
                ) -> OutputFolderError:
    """The error of a write that failed mid-comparison: what failed, what is kept, what next."""
    what = exc.filename or out
    return OutputFolderError(f"--out {out}: cannot write {what} ({exc.strerror or exc}); "
                             f"{saved} of {total} runs are saved there; once it can be "
                             f"written, finish with: {resume_command(experiment, out)}")


def _write_tables(experiment: Experiment, out: Path, all_runs: Sequence[Run],
                  rows: Sequence[Mapping[str, Any]], figures: bool, report: bool
                  ) -> tuple[pd.DataFrame, pd.DataFrame, list[Path]]:
    """Write the tables, figures, report and the finished ``experiment.json``.

    The folder stays marked finished only if every run file is there once it has been
    (:func:`missing_run_files`: files removed mid-run are counted, not trusted).
    Returns ``runs.csv`` and ``summary.csv`` as DataFrames and the files written.

    Raises
    ------
    OutputFolderError
        Run files went missing meanwhile; the folder is left unfinished.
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
    write_meta(out, experiment, len(rows), complete=True,
               files=files + [out / "experiment.toml"])
    missing = missing_run_files(out, experiment, all_runs)   # counted after, not trusted
    if missing:
        write_meta(out, experiment, len(rows), complete=False)
        shown = ", ".join(missing[:3]) + (", ..." if len(missing) > 3 else "")
        raise OutputFolderError(
            f"--out {out}: {len(missing)} run file{'s' if len(missing) > 1 else ''} went "
            f"missing while the comparison ran ({shown}); the folder is left unfinished; "
            f"finish with: {resume_command(experiment, out)}")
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

    Examples
    --------
    >>> from qpformation.experiment import load_experiment, replay_command
    >>> replay_command(load_experiment("paper"), "closed-form", 0)
    'qpformation run paper --controller closed-form --instance 0'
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

