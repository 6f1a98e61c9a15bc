"""The output folder's state: what it holds, and what a comparison may do with it."""

from __future__ import annotations

import json
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._io import atomic_write, is_temporary
from ..errors import (
    InvalidInputError,
    OutputFolderError,
)
from .build import Experiment
from .lock import LOCK
from .provenance import provenance
from .runfiles import read_run

__all__ = ["FolderState", "inspect_folder"]


_COMPARE_FORMAT = "qpformation-compare"
_TABLES = ("experiment.json", "experiment.toml", "runs.csv", "summary.csv", "summary.md",
           "report.html")
_FIGURE = re.compile(r"(fig7_y|constraints|modes|distributions|fig6_snapshots_[A-Za-z0-9_.+-]+"
                     r"|worst_[A-Za-z0-9_.+-]+)\.png")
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

    Examples
    --------
    >>> import tempfile
    >>> from qpformation.experiment import FolderState, inspect_folder
    >>> isinstance(inspect_folder(tempfile.mkdtemp()), FolderState)
    True
    """

    path: Path
    exists: bool
    results: tuple[str, ...] = ()
    foreign: tuple[str, ...] = ()
    experiment: str | None = None
    fingerprint: str | None = None
    complete: bool = False
    run_ids: frozenset[str] = frozenset()


def read_meta(path: Path) -> dict[str, Any] | None:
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

    Examples
    --------
    >>> import tempfile
    >>> from qpformation.experiment import inspect_folder
    >>> state = inspect_folder(tempfile.mkdtemp())
    >>> state.exists, state.results
    (True, ())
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
    meta = read_meta(out / "experiment.json")
    if meta is None:               # a damaged experiment.json stays a result: --force moves it
        if all(is_temporary(n) or n == LOCK or (n == "runs" and all(
                is_temporary(q.name) for q in (out / n).iterdir())) for n in results):
            results = []  # what a start killed before its first file leaves: nothing to keep
        return FolderState(out, True, tuple(results), tuple(foreign))
    fp = str(meta["fingerprint"])
    run_ids = frozenset(p.stem for p in (out / "runs").glob("*.json")
                        if read_run(p, fp) is not None) if (out / "runs").is_dir() else frozenset()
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


def decide(state: FolderState, experiment: Experiment, n_runs: int, resume: bool,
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


def check_writable(out: Path, force: bool) -> None:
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


def move_aside(state: FolderState) -> Path:
    """Move every result entry of ``state.path`` (not its lock) into a new sibling folder."""
    aside = _aside_path(state.path)
    aside.mkdir()
    for name in state.results:
        if name != LOCK:
            os.rename(state.path / name, aside / name)
    return aside


def remove_temporary(out: Path) -> None:
    """Remove what interrupted writes left in ``out`` and ``out/runs`` (``.NAME.XXXX.tmp``)."""
    for folder in (out, out / "runs"):
        if folder.is_dir():
            for p in folder.iterdir():
                if is_temporary(p.name) and p.is_file():
                    p.unlink(missing_ok=True)


def write_meta(out: Path, experiment: Experiment, n_runs: int, complete: bool,
                files: Sequence[Path] = ()) -> None:
    meta = {"format": _COMPARE_FORMAT, "experiment": experiment.name,
            "source": experiment.source, "fingerprint": experiment.fingerprint(),
            "seed": experiment.seed, "instances": experiment.instances,
            "controllers": [c.label for c in experiment.controllers], "runs": n_runs,
            "complete": complete,
            "files": sorted(str(p.relative_to(out)) for p in files),
            "provenance": provenance()}
    atomic_write(out / "experiment.json", lambda fh: json.dump(meta, fh, indent=2))
