"""Running chunks here or in a pool of worker processes; a dead worker costs its own runs."""

from __future__ import annotations

import signal
import warnings
from collections.abc import Generator, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from ..errors import WorkerDiedWarning
from ..sim.result import SimResult
from .build import Experiment
from .dask_ import execute_dask, worker_died
from .planning import Run
from .runs import run_task

__all__ = ["Interrupted"]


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

    Examples
    --------
    >>> from pathlib import Path
    >>> from qpformation.experiment import Interrupted
    >>> stopped = Interrupted(saved=3, total=10, out=Path("results/x"))
    >>> stopped.saved, stopped.total
    (3, 10)
    """

    def __init__(self, saved: int, total: int, out: Path):
        super().__init__(f"interrupted: {saved} of {total} runs saved; rerun with --resume")
        self.saved = saved
        self.total = total
        self.out = out


def _ignore_sigint() -> None:
    """Worker initialiser: Ctrl-C is the parent's to handle (no traceback per worker)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def execute(experiment: Experiment, units: Sequence[Sequence[Run]], keep: bool, jobs: int,
             client: Any, address: str | None = None
             ) -> Generator[tuple[Run, dict[str, Any], SimResult | None], None, None]:
    """Yield finished runs as their work units finish; on an early exit, stop every worker."""
    if client is not None:
        yield from execute_dask(experiment, units, keep, client, str(address))
        return
    if jobs <= 1 or len(units) <= 1:
        for unit in units:
            yield from run_task(experiment, unit, keep)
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
        futs: dict[Future[Any], list[Run]] = {pool.submit(run_task, experiment, u, keep): u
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
    if left:
        ids = [r.run_id for unit in left for r in unit]
        shown = ", ".join(ids[:3]) + (", ..." if len(ids) > 3 else "")
        warnings.warn(f"a worker process died; its {len(ids)} unfinished run"
                      f"{'s' if len(ids) > 1 else ''} ({shown}) run again, one at a time",
                      WorkerDiedWarning, stacklevel=2)
    return left


def _isolated(experiment: Experiment, unit: list[Run], keep: bool
              ) -> Iterator[tuple[Run, dict[str, Any], SimResult | None]]:
    """One unit in a process of its own; a failed row for each run if that process dies."""
    pool = ProcessPoolExecutor(max_workers=1, initializer=_ignore_sigint)
    try:
        out = pool.submit(run_task, experiment, unit, keep).result()
    except BrokenProcessPool:
        warnings.warn(f"a worker process died a third time, alone on run {unit[0].run_id}: "
                      "it is a failed row", WorkerDiedWarning, stacklevel=2)
        for run in unit:
            yield run, *worker_died(experiment, run, "the worker process died (3 times) "
                                                      "while simulating this run")
        return
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    yield from out
