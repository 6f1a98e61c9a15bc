"""Ctrl-C, wherever it lands (private): a solver cannot swallow it, start-up cannot trace it back.

OSQP installs a ``SIGINT`` handler of its own for the length of each solve and, when
the signal arrives then, ends that solve early (status ``OSQP_SIGINT``) and drops the
signal: Python never sees it. :func:`interrupts_held` blocks ``SIGINT`` in the calling
thread for the length of a block of solves, so the signal waits, pending, until the
block ends and then reaches Python's own handler (a ``KeyboardInterrupt``); the QP
backends also turn an ``OSQP_SIGINT`` status (the signal delivered to another thread
while OSQP's handler was installed) into a ``KeyboardInterrupt``. A thread inherits the
mask of the thread that starts it, so a helper thread started inside the block (the
progress bar's monitor) never takes a ``SIGINT``: the signal then always waits for the
thread that holds it back. A thread started elsewhere can still take one while OSQP's
handler is installed, and OSQP drops it if it lands after its last check of the solve.

:func:`guard_startup` is called first thing by the package when the process is the
``qpformation`` command: until the command's ``main`` takes over
(:func:`interrupts_as_usual`), Ctrl-C prints one line and exits with status 130
instead of a traceback from the middle of an import.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
from collections.abc import Iterator
from types import FrameType

__all__: list[str] = []

#: The exit status of a command ended by Ctrl-C (128 + SIGINT).
INTERRUPTED_STATUS = 130

_CAN_MASK = hasattr(signal, "pthread_sigmask")
_DEPTH = threading.local()


@contextlib.contextmanager
def interrupts_held() -> Iterator[None]:
    """Hold ``SIGINT`` back in this thread for the block; it is raised when the block ends.

    Nested blocks cost nothing (the outermost one masks). Where threads cannot mask
    signals (Windows), the block runs as it is.
    """
    depth = getattr(_DEPTH, "n", 0)
    if depth or not _CAN_MASK:
        yield
        return
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    _DEPTH.n = 1
    try:
        yield
    finally:
        _DEPTH.n = 0
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})  # a pending one fires


def _interrupted_at_startup(signum: int, frame: FrameType | None) -> None:
    """``SIGINT`` while the command starts: one line, exit status 130 (nothing is written yet)."""
    with contextlib.suppress(OSError):
        os.write(2, b"qpformation: interrupted\n")
    os._exit(INTERRUPTED_STATUS)


def is_the_command() -> bool:
    """Whether this process is the ``qpformation`` command (its script or ``python -m``)."""
    script = os.path.basename(sys.argv[0]) if sys.argv else ""
    if script in ("qpformation", "qpformation.exe", "qpformation-script.py"):
        return True
    argv = list(getattr(sys, "orig_argv", ()))
    return script == "-m" and any(a == "-m" and b == "qpformation"
                                  for a, b in zip(argv, argv[1:]))


def guard_startup() -> None:
    """In the ``qpformation`` command, make Ctrl-C during its imports one line and exit 130."""
    if is_the_command() and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _interrupted_at_startup)


def interrupts_as_usual() -> None:
    """Give ``SIGINT`` back to Python's own handler (a ``KeyboardInterrupt``)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.default_int_handler)
