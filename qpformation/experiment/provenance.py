"""Where results come from: versions, platform, git commit, source hash and command line.

:func:`provenance` is recorded in ``experiment.json`` and printed at the foot of
``report.html``, so a result file says which code produced it.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

from .._version import __version__

__all__ = ["PACKAGES", "git_commit", "provenance", "source_hash"]

PACKAGES = ("numpy", "scipy", "pandas", "matplotlib", "osqp", "cvxpy", "clarabel", "qpsolvers",
            "daqp", "highspy", "distributed")
"""The installed packages whose versions are recorded (solvers included; absent: None)."""


def _version(name: str) -> str | None:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return None


def git_commit(path: Path | None = None) -> str | None:
    """The commit of the git checkout holding ``path`` (default: this package's), or None.

    A ``+dirty`` suffix marks uncommitted changes. None outside a checkout (an
    installed package) or without git.
    """
    where = Path(path) if path is not None else Path(__file__).resolve().parent
    if path is None and not (where.parent.parent / "pyproject.toml").is_file():
        return None  # an installed package: a checkout around it is not its source
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=where, capture_output=True,
                                text=True, timeout=5, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=where, capture_output=True, text=True, timeout=5,
                               check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return commit + ("+dirty" if dirty else "") if commit else None


def source_hash(root: Path | None = None) -> str:
    """SHA-256 of the package's source files (hex): the code a result comes from.

    Every ``*.py`` file under ``root`` (default: this installed or checked-out
    package; the shipped experiment files, which travel in ``experiments/``, aside),
    in sorted order of their paths relative to ``root``, each path and content
    hashed. An installed copy without git is identified too: a checkout and an
    installed copy of the same code have the same hash.

    Parameters
    ----------
    root : Path, optional
        The package folder (default ``qpformation/`` itself).
    """
    if root is None:
        return _own_hash()                  # this process's code: hashed once
    base = Path(root)
    digest = hashlib.sha256()
    files = [p for p in base.rglob("*.py") if p.is_file()
             and p.relative_to(base).parts[0] != "experiments"]
    for path in sorted(files, key=lambda p: p.relative_to(base).as_posix()):
        digest.update(path.relative_to(base).as_posix().encode() + b"\0")
        digest.update(path.read_bytes() + b"\0")
    return digest.hexdigest()


@functools.lru_cache(maxsize=1)
def _own_hash() -> str:
    return source_hash(Path(__file__).resolve().parents[1])


def provenance() -> dict[str, Any]:
    """The facts that identify the code and machine a result comes from.

    Returns
    -------
    dict
        ``qpformation`` (version), ``python``, ``platform``, ``packages`` (name ->
        version or None, :data:`PACKAGES`), ``git_commit`` (None outside a
        checkout), ``source_sha256`` (:func:`source_hash`, always), ``command`` (the
        command line, ``sys.argv``).
    """
    return {
        "qpformation": __version__,
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "packages": {name: _version(name) for name in PACKAGES},
        "git_commit": git_commit(),
        "source_sha256": source_hash(),
        "command": list(sys.argv),
    }
