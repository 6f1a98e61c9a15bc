"""Running chunks on a Dask cluster: connecting, submitting, losing a worker or the scheduler."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import re
import socket
import warnings
from collections.abc import Iterator, Sequence
from concurrent.futures import (
    ThreadPoolExecutor,
)
from typing import Any

from ..errors import (
    InvalidInputError,
    WorkerDiedWarning,
)
from ..sim.result import SimResult
from .build import Experiment
from .planning import Run
from .runs import run_task, start_instance

__all__ = ["CONNECT_TIMEOUT"]


#: Time [s] a Dask scheduler has to answer (the first contact, and closing the client).
CONNECT_TIMEOUT = 5.0


def one_line(exc: BaseException) -> str:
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
        return one_line(exc)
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
                return one_line(exc)
            return f"no Dask scheduler answered: {one_line(exc)}"
    return None


def connect(address: str) -> Any:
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
            reason = one_line(exc)
    raise InvalidInputError(f"--scheduler {address}: cannot connect ({reason}); start a Dask "
                            "scheduler there, or drop --scheduler to run here")


def close_client(client: Any) -> None:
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


class ClusterFailure(Exception):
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
    return f"the Dask cluster at {address} failed a task ({one_line(exc)}{hint})"


def execute_dask(experiment: Experiment, units: Sequence[Sequence[Run]], keep: bool,
                  client: Any, address: str
                  ) -> Iterator[tuple[Run, dict[str, Any], SimResult | None]]:
    """Work units as tasks on a Dask cluster, yielded as they finish.

    A unit whose worker died too often (``KilledWorker``) is run again run by run; a
    run that kills its worker alone is a failed row that says so. A scheduler that
    goes away, or a task the cluster cannot run, ends the loop (``ClusterFailure``).
    """
    from distributed import KilledWorker, as_completed

    fp = experiment.fingerprint()
    pending: dict[str, tuple[Any, list[Run]]] = {}          # by task key: future, unit

    def submit(unit: Sequence[Run]) -> Any:
        # the experiment goes with every task (a few kB of plain data): scattered once,
        # its only copy would die with a worker, and every task waiting on it with it
        fut = client.submit(run_task, experiment, list(unit), keep, pure=False,
                            key=f"qpformation-{fp}-{unit[0].run_id}-{len(unit)}")
        pending[fut.key] = (fut, list(unit))
        return fut

    try:
        futs = [submit(u) for u in units]
        with client.as_current():
            done = as_completed(futs)
    except Exception as exc:  # noqa: BLE001 - the scheduler went before the first task
        raise ClusterFailure(f"lost the Dask scheduler {address} before the first run "
                              f"({type(exc).__name__})") from None
    finished = False
    try:
        for fut in done:
            unit = pending.pop(fut.key)[1]
            try:
                out = fut.result()
            except KilledWorker:
                warnings.warn(f"a Dask worker died while simulating {len(unit)} run"
                              f"{'s' if len(unit) > 1 else ''} ({unit[0].run_id}"
                              f"{', ...' if len(unit) > 1 else ''})"
                              + ("; they run again, one at a time" if len(unit) > 1
                                 else ": it is a failed row"), WorkerDiedWarning, stacklevel=2)
                if len(unit) > 1:                       # find the run at fault: one at a time
                    for run in unit:
                        done.add(submit([run]))
                    continue
                out = [(run, *worker_died(experiment, run, "the Dask worker died while "
                                           "simulating this run, on every retry"))
                       for run in unit]
            except Exception as exc:  # noqa: BLE001 - named below, in one line
                if _scheduler_lost(client, exc):
                    raise ClusterFailure(f"lost the Dask scheduler {address} mid-run "
                                          f"({type(exc).__name__})") from None
                raise ClusterFailure(_task_failure(address, exc)) from None
            yield from out
        finished = True
    finally:
        if not finished and client.status == "running":
            with contextlib.suppress(Exception):
                client.cancel([f for f, _ in pending.values()])


def worker_died(experiment: Experiment, run: Run, why: str
                 ) -> tuple[dict[str, Any], SimResult | None]:
    """The failed row of a run whose worker process died while simulating it."""
    row, _ = start_instance(experiment, experiment.controller(run.controller), run.instance)
    row.update(status="error", error=why)
    return row, None
