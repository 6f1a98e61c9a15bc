"""Run files: one per finished run, written whole, read back only when they are a run's own."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .._io import atomic_write
from ..errors import (
    QPFormationError,
    ResultFileError,
)
from ..sim.result import SimResult
from .dask_ import one_line
from .figures import safe_name
from .planning import Run
from .summary import ID_COLUMNS, describe

__all__ = ["read_runs"]


_RUN_FORMAT = "qpformation-run"


def save_result(result: SimResult, path: Path) -> None:
    """:meth:`SimResult.save` under a temporary name, then ``os.replace``."""
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        result.save(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_run(runs_dir: Path, run: Run, fingerprint: str, row: Mapping[str, Any],
               result: SimResult | None) -> None:
    doc: dict[str, Any] = {"format": _RUN_FORMAT, "fingerprint": fingerprint,
                           "run_id": run.run_id, "row": dict(row)}
    if result is not None:                       # first the trajectories, then the row
        save_result(result, runs_dir / f"{run.run_id}.npz")
        doc["result"] = f"{run.run_id}.npz"
    atomic_write(runs_dir / f"{run.run_id}.json",
                  lambda fh: json.dump(doc, fh, allow_nan=True, default=json_default))


def json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON-able: {obj!r}")


def read_run(path: Path, fingerprint: str) -> dict[str, Any] | None:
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
    >>> from qpformation.experiment import read_runs
    >>> read_runs(folder)[["controller", "instance"]].values.tolist()
    [['closed-form', 0], ['qp-exact', 0]]
    """
    path = Path(out) / "runs.csv"
    try:
        runs = pd.read_csv(path, keep_default_na=False, na_values=["", "nan", "NaN"],
                           dtype={"error": str, "warnings": str})
    except FileNotFoundError:
        raise ResultFileError(f"{path}: no such file", str(path)) from None
    except (OSError, ValueError, UnicodeDecodeError, pd.errors.ParserError) as exc:
        raise ResultFileError(f"{path}: not a table of runs ({one_line(exc)})",
                              str(path)) from None
    missing = [c for c in ID_COLUMNS if c not in runs.columns]
    if missing:
        raise ResultFileError(f"{path}: not a table of runs (no column {missing[0]!r})",
                              str(path))
    return runs
