"""Where results come from: versions, platform, git commit and command line.

:func:`provenance` is recorded in ``experiment.json`` and printed at the foot of
``report.html``, so a result file says which code produced it.
"""

from __future__ import annotations

import importlib.metadata
import platform
import subprocess
import sys
from pathlib import Path
from typing import Any

from .._version import __version__

__all__ = ["PACKAGES", "git_commit", "provenance"]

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


def provenance() -> dict[str, Any]:
    """The facts that identify the code and machine a result comes from.

    Returns
    -------
    dict
        ``qpformation`` (version), ``python``, ``platform``, ``packages`` (name ->
        version or None, :data:`PACKAGES`), ``git_commit`` (None outside a
        checkout), ``command`` (the command line, ``sys.argv``).
    """
    return {
        "qpformation": __version__,
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "packages": {name: _version(name) for name in PACKAGES},
        "git_commit": git_commit(),
        "command": list(sys.argv),
    }
