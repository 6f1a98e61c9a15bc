"""A run as a rosbag2 bag, and any bag or MCAP file read back (``rosbags``, the ``ros`` extra).

:func:`write_bag` writes a bag folder (format version 9, the MCAP storage by default
or SQLite 3) with the topics of :mod:`.topics`. :func:`read_messages` reads every
message of some topics from a bag folder or a bare ``.mcap`` file, whoever wrote it,
with the message types the recording itself defines.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from ..errors import ExportError, MissingExtraError, RecordingError
from ..sim.result import SimResult
from .cdr_ import LATCHED, codec
from .messages import Message, result_messages
from .paths import bag_target, checked_options, place_folder
from .topics import TOPICS

try:
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag2 import StoragePlugin, Writer
except ImportError as exc:  # pragma: no cover - exercised without the extra
    raise MissingExtraError(f"ROS 2 bags need rosbags ({exc.name} is missing): "
                            "pip install \"qpformation[ros]\"") from exc

__all__ = ["STORAGES", "read_messages", "topic_types", "write_bag", "write_bag_messages"]

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
"""A bag's storage plugins: ``mcap`` (ROS 2 Iron and later's default) or ``sqlite3``."""

_LATCHED = {t.name for t in TOPICS if t.latched}


def write_bag_messages(folder: Path, messages: Sequence[Message] | Iterator[Message],
                       distro: str = "jazzy", storage: str = "mcap") -> dict[str, int]:
    """Write ``messages`` (in time order) as a new bag ``folder``; messages per topic."""
    cdr = codec(distro)
    counts: dict[str, int] = {}
    with Writer(folder, version=9, storage_plugin=STORAGES[storage]) as bag:
        conns: dict[str, Any] = {}
        for topic, msgtype, stamp, value in messages:
            if topic not in conns:
                qos = [LATCHED] if topic in _LATCHED else []
                conns[topic] = bag.add_connection(topic, msgtype, typestore=cdr.store,
                                                  offered_qos_profiles=qos)
            bag.write(conns[topic], stamp, cdr.serialize(msgtype, value))
            counts[topic] = counts.get(topic, 0) + 1
    return counts


def write_bag(result: SimResult, path: str | os.PathLike[str], *, force: bool = False,
              start: float = 0.0, distro: str = "jazzy", storage: str = "mcap") -> Path:
    """Write a run as a rosbag2 bag folder (:meth:`~qpformation.SimResult.to_rosbag2`)."""
    if storage not in STORAGES:
        raise ExportError(f"rosbag2 storage {storage!r} is not one written here; choose "
                             f"one of {sorted(STORAGES)}")
    force, start = checked_options(force, start)
    target = bag_target(path, force)
    codec(distro)                                  # an unknown distribution, before writing
    place_folder(target, lambda new: write_bag_messages(
        new, result_messages(result, float(start)), distro, storage))
    return target


def topic_types(path: Path) -> dict[str, str]:
    """Every topic of a bag folder or ``.mcap`` file and its message type."""
    with _open(path) as reader:
        return {c.topic: c.msgtype for c in reader.connections}


def read_messages(path: Path, topics: Sequence[str]
                  ) -> Iterator[tuple[str, int, Any]]:
    """``(topic, log time [ns], message)`` of ``topics``, in the recording's order."""
    with _open(path) as reader:
        conns = [c for c in reader.connections if c.topic in set(topics)]
        for conn, stamp, raw in reader.messages(connections=conns):
            yield conn.topic, stamp, reader.deserialize(raw, conn.msgtype)


class _open:
    """An open ``AnyReader`` on a bag folder or an ``.mcap`` file, or a RecordingError."""

    def __init__(self, path: Path):
        self.path = path
        self.reader: Any = None

    def __enter__(self) -> Any:
        p = self.path
        if not p.exists():
            raise RecordingError(f"{p}: no such file or folder", str(p))
        if p.is_file() and p.suffix != ".mcap":
            raise RecordingError(f"{p}: not a recording (a rosbag2 folder or an .mcap file)",
                                 str(p))
        try:
            self.reader = AnyReader([p])
            self.reader.open()
        except Exception as exc:
            raise RecordingError(f"{p}: cannot be read as a ROS 2 recording "
                                 f"({type(exc).__name__}: {exc})", str(p)) from exc
        return self.reader

    def __exit__(self, *exc: Any) -> None:
        if self.reader is not None:
            self.reader.close()
