"""The process's files and streams (private): atomic writes, and C output silenced or caught.

:func:`atomic_write` leaves nothing half-written under a final name; :func:`silenced`
sends the C-level standard output (and error) of a solver to ``/dev/null`` or to a
buffer, the one place where file descriptors are redirected.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["Caught", "atomic_write", "is_temporary", "silenced"]

_UMASK = os.umask(0o022)
os.umask(_UMASK)


def atomic_write(path: Path, write: Callable[[Any], Any], mode: str = "w") -> None:
    """Write through a temporary file in the same folder, then ``os.replace`` it.

    The temporary file is named ``.NAME.XXXX.tmp`` (:func:`is_temporary`); a write that
    fails removes it where the folder still allows (an ``OSError`` that names no file
    is given ``path`` as its ``filename``). The file
    gets the permissions of an ordinary new file (``0o666`` less the umask), not
    ``mkstemp``'s private ``0o600``.

    Parameters
    ----------
    path : Path
        The final file.
    write : callable
        ``write(fh)`` writes the content to the open file object ``fh``.
    mode : str
        ``"w"`` (UTF-8 text) or ``"wb"`` (bytes).
    """
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        encoding = None if "b" in mode else "utf-8"
        with os.fdopen(fd, mode, encoding=encoding) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except BaseException as exc:
        if isinstance(exc, OSError) and exc.filename is None:
            exc.filename = str(path)       # a full disk's ENOSPC names no file: name it
        with contextlib.suppress(OSError):  # a folder made read-only keeps it (.*.tmp)
            if os.path.exists(tmp):
                os.unlink(tmp)
        raise


def is_temporary(name: str) -> bool:
    """Whether ``name`` is a temporary file left by an interrupted :func:`atomic_write`."""
    return name.startswith(".") and name.endswith(".tmp")


try:
    _LIBC: Any = ctypes.CDLL(None)
except OSError:  # pragma: no cover - a platform without a C library to flush
    _LIBC = None
_DEPTH = [0]


class Caught:
    """What :func:`silenced` caught (``capture=True``): the text, once the block has ended."""

    text: str = ""


@contextmanager
def silenced(capture: bool = False, stderr: bool = False) -> Iterator[Caught]:
    """Send the process's standard output to ``/dev/null`` (or a buffer) for a block.

    OSQP prints "Polishing not needed" whatever its ``verbose`` says, from C and through
    Python's ``sys.stdout`` (in a Jupyter kernel the cell's output), so the solvers'
    calls run inside this: both the file descriptor and ``sys.stdout`` are redirected.
    Python's and C's buffers are flushed before the streams come back. Nested blocks
    cost nothing (the outermost one redirects), but for ``capture=True``, which always
    catches its own block's C-level output (standard output, and standard error with
    ``stderr=True``) into :attr:`Caught.text`.
    """
    caught = Caught()
    if _DEPTH[0] and not capture:
        yield caught
        return
    fds = (1, 2) if stderr else (1,)
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(fd) for fd in fds]
    sink = tempfile.TemporaryFile() if capture else open(os.devnull, "wb")  # noqa: SIM115
    for fd in fds:
        os.dup2(sink.fileno(), fd)
    python_out = sys.stdout
    if not capture:
        sys.stdout = io.StringIO()            # Python-level prints (a kernel's cell output)
    _DEPTH[0] += 1
    try:
        yield caught
    finally:
        _DEPTH[0] -= 1
        sys.stdout = python_out
        if _LIBC is not None:
            _LIBC.fflush(None)                    # C's buffers, before the streams come back
        for fd, old in zip(fds, saved):
            os.dup2(old, fd)
            os.close(old)
        if capture:
            sink.seek(0)
            caught.text = sink.read().decode(errors="replace")
        sink.close()
