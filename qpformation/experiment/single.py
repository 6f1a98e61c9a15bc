"""One run of an experiment by itself, with its figures, in a folder of its own."""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._io import atomic_write, is_temporary
from .._validate import legal_path
from ..errors import (
    OutputFolderError,
)
from ..sim.result import SimResult
from .build import Experiment
from .figures import run_figures, safe_name
from .folder import check_writable, read_meta
from .runfiles import json_default, save_result
from .runs import run_one

__all__ = ["RunOutput", "run_folder", "run_single"]

log = logging.getLogger(__name__)


_RUN_FOLDER_FILES = frozenset({"run.json", "result.npz", "fig7_y.png", "fig6_snapshots.png",
                               "modes.png", "constraints.png"})


def run_folder(experiment: Experiment, label: str, instance: int,
               out: str | Path | None = None) -> Path:
    """The folder ``run`` writes one run into, checked before anything is written.

    The default is ``results/run-NAME-LABEL-K``, a name of its own, so a run never
    lands in a ``compare`` folder.

    Parameters
    ----------
    experiment : Experiment
    label : str
        Controller label.
    instance : int
        Scenario instance.
    out : str or Path, optional
        The folder asked for.

    Raises
    ------
    OutputFolderError
        ``out`` is (or is inside) a ``compare`` folder, holds other files, or holds
        another run.

    Examples
    --------
    >>> from qpformation.experiment import load_experiment, run_folder
    >>> run_folder(load_experiment("paper"), "closed-form", 0).as_posix()
    'results/run-paper-closed-form-0'
    """
    safe = safe_name(label)
    path = legal_path(out if out is not None else Path("results") / (
        f"run-{safe_name(experiment.name)}-{safe}-{instance}"), "--out", OutputFolderError)
    check_writable(path, False)
    for parent in path.resolve().parents:
        if read_meta(parent / "experiment.json") is not None:
            raise OutputFolderError(f"--out {path}: is inside the compare folder {parent}; run "
                                    "writes one run elsewhere: drop --out (default "
                                    "results/run-...) or choose another folder")
    if not path.is_dir():
        return path
    names = {p.name for p in path.iterdir() if not is_temporary(p.name)}
    if "experiment.json" in names or "runs" in names:
        raise OutputFolderError(f"--out {path}: is a compare folder; run writes one run "
                                "elsewhere: drop --out (default results/run-...) or choose "
                                "another folder")
    other = sorted(names - _RUN_FOLDER_FILES)
    if other:
        raise OutputFolderError(f"--out {path}: holds files run does not write "
                                f"({', '.join(other[:3])}); choose a new or empty folder")
    if "run.json" in names:
        try:
            old = json.loads((path / "run.json").read_text(encoding="utf-8"))
        except (OSError, ValueError):
            old = {}
        if not isinstance(old, dict):
            old = {}
        same = (old.get("experiment"), old.get("instance"), old.get("controller")) == (
            experiment.name, instance, label)
        if not same:
            raise OutputFolderError(
                f"--out {path}: holds another run ({old.get('experiment')!r}, instance "
                f"{old.get('instance')!r}, {old.get('controller')!r}); choose another folder")
    return path


@dataclass
class RunOutput:
    """What :func:`run_single` did.

    Attributes
    ----------
    row : dict
        The run's ``runs.csv`` row.
    result : SimResult or None
        Its trajectories (None if the run failed).
    out : Path
        The folder written.
    files : list of Path
        Files written.

    Examples
    --------
    >>> import tempfile
    >>> from qpformation.experiment import parse_experiment, run_single, RunOutput
    >>> experiment = parse_experiment('''
    ... [experiment]
    ... name = "tiny"
    ... seed = 1
    ... [scenario]
    ... builtin = "paper_line"
    ... duration = 2.0
    ... [[controllers]]
    ... name = "closed-form"
    ... ''')
    >>> output = run_single(experiment, "closed-form", out=tempfile.mkdtemp() + "/one")
    >>> output.row["status"], sorted(p.name for p in output.files)[:3]
    ('ok', ['constraints.png', 'fig6_snapshots.png', 'fig7_y.png'])
    >>> isinstance(output, RunOutput)
    True
    """

    row: dict[str, Any]
    result: SimResult | None
    out: Path
    files: list[Path]


def run_single(experiment: Experiment, label: str, instance: int = 0,
               out: str | Path | None = None) -> RunOutput:
    """Simulate one run and write ``run.json``, ``result.npz`` and its figures.

    Parameters
    ----------
    experiment : Experiment
    label : str
        Controller label.
    instance : int
        Scenario instance.
    out : str or Path, optional
        Output folder (:func:`run_folder`; checked before anything is written).

    Examples
    --------
    >>> import tempfile
    >>> from qpformation.experiment import parse_experiment, run_single
    >>> experiment = parse_experiment('''
    ... [experiment]
    ... name = "tiny"
    ... seed = 1
    ... [scenario]
    ... builtin = "paper_line"
    ... duration = 2.0
    ... [[controllers]]
    ... name = "closed-form"
    ... ''')
    >>> output = run_single(experiment, "closed-form", out=tempfile.mkdtemp() + "/one")
    >>> output.row["status"], sorted(p.name for p in output.files)[:3]
    ('ok', ['constraints.png', 'fig6_snapshots.png', 'fig7_y.png'])
    """
    experiment.seed_of(instance)  # checks the range
    experiment.controller(label)
    experiment.scenario(instance)  # an instance that cannot be built: before any file
    folder = run_folder(experiment, label, instance, out)
    folder.mkdir(parents=True, exist_ok=True)
    row, result = run_one(experiment, instance, label, keep_result=True)
    atomic_write(folder / "run.json",
                 lambda fh: json.dump(row, fh, indent=1, allow_nan=True, default=json_default))
    files = [folder / "run.json"]
    if result is not None:
        save_result(result, folder / "result.npz")
        files.append(folder / "result.npz")
        files += [p for _, p in run_figures(result, folder, label)]
    log.info("%s, instance %d: wrote %s in %s", label, instance,
             ", ".join(p.name for p in files), folder)
    return RunOutput(row, result, folder, files)
