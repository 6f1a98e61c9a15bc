"""Reading a result file defensively (private).

:func:`read` returns the keyword arguments of a :class:`~qpformation.SimResult`
from a file written by ``SimResult.save``, or raises one
:class:`~qpformation.errors.ResultFileError` that names the file and what is wrong
with it: not there, not a zip archive, truncated, a corrupt member, metadata that
is not JSON or lacks a key, a member array missing or of the wrong shape, type or
values. Each member's size is read from its header and checked against
:data:`qpformation.limits.MEMORY_BUDGET` before it is decompressed. What loads
has the shapes and values every reader of a result relies on
(``metrics.summary``, ``to_frame``, the plots).
"""

from __future__ import annotations

import json
import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import limits
from .._validate import check_nesting, regular_file
from ..errors import ResultFileError
from ..model.modes import Mode

__all__: list[str] = []

FORMAT = "qpformation-result"
FORMAT_VERSION = 1

#: float members that must be finite (``alpha`` is NaN where a robot is not CRITICAL)
_FINITE = ("t", "positions", "commands", "velocities", "constraint_values", "delta",
           "speed_factor", "states", "control_time")


class _Bad(Exception):
    """What is wrong, before the file's name is put in front of it."""


def read(path: Path, array_names: tuple[str, ...]) -> dict[str, Any]:
    """The keyword arguments of ``SimResult`` stored in ``path``.

    Parameters
    ----------
    path : Path
        The ``.npz`` file.
    array_names : tuple of str
        The array members a result has (``SimResult._ARRAYS``).

    Raises
    ------
    ResultFileError
        Naming ``path`` and what is wrong with it.
    """
    try:
        members = _members(path)
        doc = _metadata(members.pop("__meta__", None))
        return _check(members, doc, array_names)
    except _Bad as exc:
        raise ResultFileError(f"{path}: {exc}", str(path)) from exc.__cause__


def _members(path: Path) -> dict[str, NDArray[Any]]:
    """Every ``.npy`` member of the archive, each checked against the memory budget."""
    if not path.exists():
        raise _Bad("no such file")
    if path.is_dir():
        raise _Bad("is a folder, not a result file")
    regular_file(path, "a result file", _Bad)   # a pipe or a device would never end
    try:
        zf = zipfile.ZipFile(path)
    except Exception as exc:
        size = path.stat().st_size
        why = "empty" if size == 0 else f"{type(exc).__name__}: {exc}"
        raise _Bad(f"not a qpformation result file (not a zip archive: {why}); "
                   "it may be truncated") from exc
    out: dict[str, NDArray[Any]] = {}
    total = 0
    with zf:
        for info in zf.infolist():
            name = info.filename
            if not name.endswith(".npy"):
                raise _Bad(f"not a qpformation result file (member {name!r} is not an array)")
            key = name[:-4]
            try:
                with zf.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    if version == (1, 0):
                        shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
                    else:
                        shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
                if dtype.hasobject:
                    raise _Bad(f"member {key!r} holds Python objects (dtype {dtype}); "
                               "result files hold plain arrays only")
                size = math.prod(shape) * dtype.itemsize
                total += size
                if key == "__meta__" and size > limits.MAX_METADATA_BYTES:
                    raise _Bad(f"its metadata would take {limits.format_bytes(size)}, over the "
                               f"limit of {limits.format_bytes(limits.MAX_METADATA_BYTES)} "
                               "(qpformation.limits.MAX_METADATA_BYTES)")
                if total > limits.MEMORY_BUDGET:
                    raise _Bad(f"its arrays would take {limits.format_bytes(total)} or more "
                               f"(member {key!r} is {shape} of {dtype}), over the memory "
                               f"budget of {limits.format_bytes(limits.MEMORY_BUDGET)} "
                               "(qpformation.limits.MEMORY_BUDGET)")
                with zf.open(info) as fh:
                    out[key] = np.lib.format.read_array(fh, allow_pickle=False)
            except _Bad:
                raise
            except Exception as exc:
                raise _Bad(f"member {key!r} is corrupt or truncated "
                           f"({type(exc).__name__}: {exc})") from exc
    return out


def _metadata(raw: NDArray[Any] | None) -> dict[str, Any]:
    """The decoded metadata document, with its keys checked."""
    if raw is None:
        raise _Bad("not a qpformation result file (no '__meta__' member)")
    if raw.dtype != np.uint8 or raw.ndim != 1:
        raise _Bad(f"metadata must be bytes (uint8, 1-d), got {raw.dtype} of shape {raw.shape}")
    try:
        doc = json.loads(raw.tobytes().decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise _Bad(f"metadata is not JSON ({type(exc).__name__}: {exc})") from exc
    except RecursionError:
        raise _Bad(f"metadata: lists and tables nested more than {limits.MAX_NESTING} deep "
                   "(qpformation.limits.MAX_NESTING)") from None
    check_nesting(doc, "metadata", _Bad)
    if not isinstance(doc, dict):
        raise _Bad(f"metadata must be a JSON object, got {type(doc).__name__}")
    if doc.get("format") != FORMAT:
        raise _Bad(f"not a qpformation result file (format {doc.get('format')!r}, "
                   f"expected {FORMAT!r})")
    version = doc.get("format_version")
    if isinstance(version, bool) or not isinstance(version, int) or not (
            1 <= version <= FORMAT_VERSION):
        raise _Bad(f"format_version {version!r} is not one this version reads "
                   f"(1 to {FORMAT_VERSION})")
    for key, kind in (("robots", list), ("constraint_labels", list), ("faults", list),
                      ("meta", dict)):
        if key not in doc:
            raise _Bad(f"metadata has no {key!r}")
        if not isinstance(doc[key], kind):
            raise _Bad(f"metadata {key!r} must be a JSON {kind.__name__}, "
                       f"got {type(doc[key]).__name__}")
    return doc


def _names(value: list[Any], what: str, unique: bool = True) -> tuple[str, ...]:
    if not all(isinstance(x, str) for x in value):
        raise _Bad(f"metadata {what!r} must be a list of names (str)")
    if unique and len(set(value)) != len(value):
        raise _Bad(f"metadata {what!r} has a name twice")
    return tuple(value)


def _number(meta: dict[str, Any], key: str) -> float:
    x = meta.get(key)
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        raise _Bad(f"metadata meta[{key!r}] must be a finite number, got {x!r}")
    return float(x)


def _rows(meta: dict[str, Any], key: str, length: int, n: int) -> None:
    x = meta.get(key)
    if (not isinstance(x, list) or len(x) != length
            or not all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < n
                       for i in x)):
        raise _Bad(f"metadata meta[{key!r}] must be {length} robot rows in [0, {n}), "
                   f"got {x!r}"[:300])


def _floats(meta: dict[str, Any], key: str, shape: tuple[int, ...]) -> None:
    try:
        a = np.asarray(meta.get(key), dtype=float)
    except (TypeError, ValueError):
        a = np.asarray(np.nan)
    if a.shape != shape or not np.isfinite(a).all():
        raise _Bad(f"metadata meta[{key!r}] must be finite numbers of shape {shape}")


def _check(members: dict[str, NDArray[Any]], doc: dict[str, Any],
           array_names: tuple[str, ...]) -> dict[str, Any]:
    robots = _names(doc["robots"], "robots")
    labels = _names(doc["constraint_labels"], "constraint_labels", unique=False)
    if not robots:
        raise _Bad("metadata 'robots' is empty")
    if not all(isinstance(f, dict) for f in doc["faults"]):
        raise _Bad("metadata 'faults' must be a list of JSON objects")
    meta = doc["meta"]
    n, m = len(robots), len(labels)
    if not _number(meta, "dt") > 0:
        raise _Bad(f"metadata meta['dt'] must be > 0, got {meta['dt']!r}")
    lead = meta.get("lead")
    if isinstance(lead, bool) or not isinstance(lead, int) or not 0 <= lead < n:
        raise _Bad(f"metadata meta['lead'] must be a robot row in [0, {n}), got {lead!r}")
    _rows(meta, "leader", n, n)
    _rows(meta, "source", m, n)
    _rows(meta, "target", m, n)
    _floats(meta, "offset", (n, 2))
    leads = meta.get("leads", [lead])
    if not isinstance(leads, list) or not leads or not all(
            isinstance(r, int) and not isinstance(r, bool) and 0 <= r < n for r in leads):
        raise _Bad(f"metadata meta['leads'] must be a list of robot rows in [0, {n}), "
                   f"got {leads!r}")
    _floats(meta, "goal", (2,) if len(leads) == 1 else (len(leads), 2))
    for key in ("state_names", "input_names"):
        if not isinstance(meta.get(key), list) or not all(
                isinstance(x, str) for x in meta[key]):
            raise _Bad(f"metadata meta[{key!r}] must be a list of names (str)")
    if not isinstance(meta.get("controller", {}), dict):
        raise _Bad("metadata meta['controller'] must be a JSON object")
    s, k = len(meta["state_names"]), len(meta["input_names"])
    if s < 2 or meta["state_names"][:2] != ["x", "y"]:
        raise _Bad("metadata meta['state_names'] must begin with 'x', 'y'")

    for key in array_names:
        if key not in members:
            raise _Bad(f"member array {key!r} is missing")
    t = members["t"]
    if t.ndim != 1 or len(t) < 1:
        raise _Bad(f"member 't' must be a non-empty 1-d array, got shape {t.shape}")
    T = len(t)
    shapes = {"t": (T,), "positions": (T, n, 2), "commands": (T, n, 2),
              "velocities": (T, n, 2), "modes": (T, n), "alpha": (T, n),
              "constraint_values": (T, m), "delta": (m,), "speed_factor": (T, n),
              "states": (T, n, s), "inputs": (T, n, k), "limited": (T, n),
              "control_time": (T,)}
    out: dict[str, Any] = {}
    for key in array_names:
        a = members.pop(key)
        want = shapes[key]
        if a.shape != want:
            raise _Bad(f"member {key!r} has shape {a.shape}; {T} samples, {n} robots and "
                       f"{m} constraint edges make it {want}")
        if key == "modes":
            if a.dtype.kind not in "iu" or (a.size and not np.isin(a, list(Mode)).all()):
                raise _Bad(f"member 'modes' must hold Mode values {[int(x) for x in Mode]}")
            a = a.astype(np.int8)
        elif key == "limited":
            if a.dtype.kind != "b":
                raise _Bad(f"member 'limited' must be bool, got {a.dtype}")
        else:
            if a.dtype.kind not in "iuf":
                raise _Bad(f"member {key!r} must hold numbers, got {a.dtype}")
            a = a.astype(np.float64)
            if key in _FINITE and not np.isfinite(a).all():
                where = np.argwhere(~np.isfinite(a))[0]
                raise _Bad(f"member {key!r} is not finite at index {tuple(where.tolist())}")
            if key == "alpha" and np.isinf(a).any():      # NaN (not CRITICAL) or a number
                where = np.argwhere(np.isinf(a))[0]
                raise _Bad(f"member 'alpha' is infinite at index {tuple(where.tolist())}; it "
                           "holds numbers, or NaN where a robot is not CRITICAL")
        out[key] = a
    if np.any(np.diff(out["t"]) <= 0):
        raise _Bad("member 't' must increase")
    info: dict[str, NDArray[Any]] = {}
    for key, a in members.items():
        if not key.startswith("info."):
            raise _Bad(f"unexpected member {key!r}")
        if a.ndim < 1 or a.shape[0] != T:
            raise _Bad(f"member {key!r} must have one row per sample ({T}), "
                       f"got shape {a.shape}")
        info[key[5:]] = a
    return dict(robots=robots, constraint_labels=labels, info=info, faults=doc["faults"],
                meta=meta, **out)
