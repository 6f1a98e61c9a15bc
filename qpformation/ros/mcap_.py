"""A run as one MCAP file of ROS 2 messages (``mcap``, the ``ros`` extra).

The file has the ``ros2`` profile: one ``ros2msg`` schema per message type (its
definition text with its dependencies), one channel per topic with ``cdr`` messages,
zstd-compressed chunks with their indexes, and a ``qpformation`` metadata record.
Foxglove, ``ros2 bag play`` (with the MCAP storage plugin), ``rosbags`` and the
``mcap`` readers open it.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable
from pathlib import Path
from typing import IO, Any

from .._version import __version__
from ..errors import MissingExtraError
from ..sim.result import SimResult
from .cdr_ import LATCHED, Codec, codec, qos_yaml
from .messages import FORMAT, Message, result_messages
from .paths import checked_options, mcap_target, place_file
from .topics import TOPICS

try:
    from mcap.writer import CompressionType, Writer
except ImportError as exc:  # pragma: no cover - exercised without the extra
    raise MissingExtraError(f"an MCAP export needs mcap ({exc.name} is missing): "
                            "pip install \"qpformation[ros]\"") from exc

__all__ = ["write_mcap", "write_messages"]

_LATCHED = {t.name for t in TOPICS if t.latched}


def write_messages(stream: IO[bytes], messages: Iterable[Message], cdr: Codec,
                   metadata: dict[str, str] | None = None) -> dict[str, int]:
    """Write ``messages`` (in time order) as an MCAP file to the binary ``stream``.

    Parameters
    ----------
    stream : binary file
    messages : iterable of (topic, msgtype, stamp [ns], message dict)
    cdr : Codec
        The message types they are written with.
    metadata : dict of str to str, optional
        The ``qpformation`` metadata record.

    Returns
    -------
    dict of str to int
        Messages written per topic.
    """
    writer = Writer(stream, compression=CompressionType.ZSTD)
    writer.start(profile="ros2", library=f"qpformation {__version__}")
    schemas: dict[str, int] = {}
    channels: dict[str, int] = {}
    counts: dict[str, int] = {}
    for topic, msgtype, stamp, value in messages:
        if msgtype not in schemas:
            text, _ = cdr.definition(msgtype)
            schemas[msgtype] = writer.register_schema(msgtype, "ros2msg", text.encode())
        if topic not in channels:
            meta = {"offered_qos_profiles": qos_yaml([LATCHED])} if topic in _LATCHED else {}
            channels[topic] = writer.register_channel(topic, "cdr", schemas[msgtype], meta)
        seq = counts.get(topic, 0)
        writer.add_message(channels[topic], stamp, cdr.serialize(msgtype, value), stamp, seq)
        counts[topic] = seq + 1
    if metadata:
        writer.add_metadata("qpformation", metadata)
    writer.finish()
    return counts


def write_mcap(result: SimResult, path: str | os.PathLike[str], *, force: bool = False,
               start: float = 0.0, distro: str = "jazzy") -> Path:
    """Write a run as an MCAP file (:meth:`~qpformation.SimResult.to_mcap`)."""
    force, start = checked_options(force, start)
    target = mcap_target(path, force)
    cdr = codec(distro)
    meta = result.meta
    record = {"format": FORMAT, "version": __version__, "distro": distro,
              "robots": json.dumps(list(result.robots)),
              "scenario": str(meta.get("scenario", {}).get("name", "")),
              "controller": result.controller, "dt": repr(result.dt),
              "samples": str(len(result.t)), "start": repr(float(start))}

    def write(fh: Any) -> None:
        write_messages(fh, result_messages(result, float(start)), cdr, record)

    place_file(target, write)
    return target
