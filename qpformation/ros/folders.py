"""Exports of the runs a command wrote: a result file, a ``run`` folder, a compare's worst runs."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import ExportError, InvalidTypeError, ResultFileError
from ..experiment import Run, load_experiment, read_runs, run_one, worst_runs
from ..experiment.figures import safe_name
from ..sim.result import SimResult
from .paths import checked_options

__all__ = ["Exported", "export_compare", "export_result", "load_source"]


@dataclass(frozen=True)
class Exported:
    """One run exported.

    Attributes
    ----------
    path : Path
        The file or bag folder written.
    label : str
        The run: ``"result"``, or a compare's ``"LABEL, instance K"``.
    samples : int
        Samples of the run.
    size : int
        Bytes written.
    """

    path: Path
    label: str
    samples: int
    size: int


def _size(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())
    return path.stat().st_size


def _write(result: SimResult, to: Path, fmt: str, force: bool, start: float, distro: str,
           storage: str) -> Path:
    if fmt == "mcap":
        return result.to_mcap(to, force=force, start=start, distro=distro)
    return result.to_rosbag2(to, force=force, start=start, distro=distro, storage=storage)


def load_source(source: str | os.PathLike[str]) -> SimResult:
    """The run of a result file (``.npz``) or of a ``run`` folder (its ``result.npz``).

    Raises
    ------
    ResultFileError
        Not such a file or folder (a compare folder is named as such).
    """
    if not isinstance(source, (str, os.PathLike)):
        raise InvalidTypeError(f"an export takes a result file or folder, got {source!r}")
    p = Path(source)
    if p.is_dir():
        if (p / "runs.csv").exists():
            raise ResultFileError(f"{p}: is a compare folder; export its worst runs "
                                  "(qpformation export DIR --worst N --to FOLDER)", str(p))
        p = p / "result.npz"
    return SimResult.load(p)


def export_result(source: str | os.PathLike[str], to: str | os.PathLike[str], *,
                  force: bool = False, start: float = 0.0, distro: str = "jazzy",
                  storage: str = "mcap") -> Exported:
    """Export the run of a result file or ``run`` folder to ``to`` (``.mcap``: one file)."""
    result = load_source(source)
    fmt = "mcap" if Path(os.fspath(to)).suffix == ".mcap" else "rosbag2"
    path = _write(result, Path(to), fmt, force, start, distro, storage)
    return Exported(path, "result", len(result.t), _size(path))


def export_compare(folder: str | os.PathLike[str], to: str | os.PathLike[str], *,
                   count: int = 1, fmt: str = "mcap", force: bool = False, start: float = 0.0,
                   distro: str = "jazzy", storage: str = "mcap") -> list[Exported]:
    """Each controller's ``count`` worst runs of a compare folder (largest ``max_g`` first).

    A run whose trajectories the folder keeps is read from them; the others (a
    sweep's) are simulated again from their seeds, as the compare's figures are.
    Each goes into the folder ``to`` as ``worst_LABEL_K.mcap`` (or a bag
    ``worst_LABEL_K``).

    Parameters
    ----------
    folder : str or Path
        A folder written by ``qpformation compare``.
    to : str or Path
        The folder the exports go into (made if missing).
    count : int
        Runs per controller.
    fmt : str
        ``"mcap"`` or ``"rosbag2"``.
    force, start, distro, storage
        As in :func:`~qpformation.ros.export`.

    Raises
    ------
    ExportError
        ``to`` is a file, or an export is already there and ``force`` is not given.
    ResultFileError
        ``folder`` is not a compare folder.
    """
    force, start = checked_options(force, start)
    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise InvalidTypeError(f"export: count (--worst) must be a whole number of runs >= 1, "
                               f"got {count!r}")
    if fmt not in ("mcap", "rosbag2"):
        raise ExportError(f"export format {fmt!r} is not one written; choose mcap or rosbag2")
    src = Path(folder)
    if not (src / "runs.csv").is_file() or not (src / "experiment.toml").is_file():
        raise ResultFileError(f"{src}: not a compare folder (no runs.csv and "
                              "experiment.toml)", str(src))
    experiment = load_experiment(src / "experiment.toml")
    labels = [c.label for c in experiment.controllers]
    worst = worst_runs(read_runs(src), labels, count=count)
    out = Path(to)
    if out.exists() and not out.is_dir():
        raise ExportError(f"{out}: is a file; the worst runs go into a folder", str(out))
    out.mkdir(parents=True, exist_ok=True)
    done = []
    for label, rows in worst.items():
        j = labels.index(label)
        for k in rows["instance"].astype(int):
            stored = src / "runs" / f"{Run(int(k), label, j).run_id}.npz"
            result = (SimResult.load(stored) if stored.is_file()
                      else run_one(experiment, int(k), label, keep_result=True)[1])
            if result is None:
                continue
            name = f"worst_{safe_name(label)}_{k}" + (".mcap" if fmt == "mcap" else "")
            path = _write(result, out / name, fmt, force, start, distro, storage)
            done.append(Exported(path, f"{label}, instance {k}", len(result.t), _size(path)))
    return done
