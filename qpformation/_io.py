"""Atomic file writes (private): nothing half-written is ever left under a final name."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["atomic_write", "is_temporary"]

_UMASK = os.umask(0o022)
os.umask(_UMASK)


def atomic_write(path: Path, write: Callable[[Any], Any], mode: str = "w") -> None:
    """Write through a temporary file in the same folder, then ``os.replace`` it.

    The temporary file is named ``.NAME.XXXX.tmp`` (:func:`is_temporary`). The file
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
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def is_temporary(name: str) -> bool:
    """Whether ``name`` is a temporary file left by an interrupted :func:`atomic_write`."""
    return name.startswith(".") and name.endswith(".tmp")
