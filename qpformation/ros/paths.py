"""Where an export goes: the path checked first, the file or folder put in place whole.

Nothing is replaced without ``force``; with it, a file is replaced by a file and a
bag by a bag, never a folder of other files. The export is written under a
temporary name beside its path and renamed, so no half-written file or bag is ever
left under the path.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from .. import _validate as v
from .._io import atomic_write
from ..errors import ExportError, InvalidTypeError

__all__ = ["bag_target", "checked_options", "mcap_target", "place_file", "place_folder"]


def checked_options(force: Any, start: Any) -> tuple[bool, float]:
    """An export's ``force`` (bool) and ``start`` [s] (a finite number), checked."""
    return v.flag(force, "export: force"), v.real(start, "export: start")


def _path(path: Any, what: str) -> Path:
    if not isinstance(path, (str, os.PathLike)) or str(path) == "":
        raise InvalidTypeError(f"{what} takes a path, got {path!r}")
    p = Path(path)
    if not p.parent.is_dir():
        raise ExportError(f"{p}: its folder {p.parent} does not exist", str(p))
    return p


def mcap_target(path: Any, force: bool) -> Path:
    """The ``.mcap`` file an export may write (``force``: one there may be replaced).

    Raises
    ------
    ExportError
        The name does not end in ``.mcap``, its folder does not exist, a folder has
        that name, or a file does and ``force`` is not given.
    """
    p = _path(path, "an MCAP export")
    force, _ = checked_options(force, 0.0)
    if p.suffix != ".mcap":
        raise ExportError(f"{p}: an MCAP file's name ends in .mcap (a rosbag2 bag is a "
                          "folder: export to a path without .mcap)", str(p))
    if p.is_dir():
        raise ExportError(f"{p}: is a folder; an MCAP export is one file", str(p))
    if p.exists() and not force:
        raise ExportError(f"{p}: exists; not replacing it without force (--force)", str(p))
    return p


def bag_target(path: Any, force: bool) -> Path:
    """The rosbag2 folder an export may write (``force``: a bag there may be replaced).

    Raises
    ------
    ExportError
        The name ends in ``.mcap``, its folder does not exist, a file has that name,
        a folder does and ``force`` is not given, or the folder is neither empty nor
        a bag (it has no ``metadata.yaml``).
    """
    p = _path(path, "a rosbag2 export")
    force, _ = checked_options(force, 0.0)
    if p.suffix == ".mcap":
        raise ExportError(f"{p}: a rosbag2 bag is a folder; for one MCAP file use "
                          "to_mcap (or qpformation export --to FILE.mcap)", str(p))
    if p.exists():
        if not p.is_dir():
            raise ExportError(f"{p}: is a file; a rosbag2 bag is a folder", str(p))
        if not force:
            raise ExportError(f"{p}: exists; not replacing it without force (--force)",
                              str(p))
        if any(p.iterdir()) and not (p / "metadata.yaml").exists():
            raise ExportError(f"{p}: is a folder of other files (no metadata.yaml), not a "
                              "bag; not replacing it even with force", str(p))
    return p


def place_file(path: Path, write: Callable[[Any], Any]) -> None:
    """Write a binary file through ``write(fh)`` under a temporary name, then rename it."""
    try:
        atomic_write(path, write, mode="wb")
    except OSError as exc:
        raise ExportError(f"{path}: cannot be written ({type(exc).__name__}: "
                          f"{exc.strerror or exc})", str(path)) from exc


def place_folder(path: Path, write: Callable[[Path], Any]) -> None:
    """Write a folder through ``write(new)`` (``new`` does not exist yet), then rename it."""
    work = Path(tempfile.mkdtemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"))
    new = work / path.name
    try:
        write(new)
        if path.exists():
            old = work / ".replaced"
            os.replace(path, old)
        os.replace(new, path)
    except OSError as exc:
        raise ExportError(f"{path}: cannot be written ({type(exc).__name__}: "
                          f"{exc.strerror or exc})", str(path)) from exc
    finally:
        shutil.rmtree(work, ignore_errors=True)
