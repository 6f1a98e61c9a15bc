"""A Foxglove WebSocket server that carries a run's ROS 2 messages (``foxglove-sdk``, ``live``).

:class:`FoxgloveSink` serves, on ``ws://HOST:PORT``, one channel per topic of
:mod:`.topics` with the message's ``ros2msg`` schema and ``cdr`` messages, the same
bytes an export writes: open Foxglove, connect to the address, and the robots, their
graphs and the world appear as they move (3D panel, frame ``map``).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from .. import _validate as v
from ..errors import InvalidInputError, MissingExtraError
from .cdr_ import codec
from .messages import Message

try:
    import foxglove
except ImportError as exc:  # pragma: no cover - exercised without the extra
    raise MissingExtraError(f"a live view needs foxglove-sdk ({exc.name} is missing): "
                            "pip install \"qpformation[live]\"") from exc

__all__ = ["FoxgloveSink"]


class FoxgloveSink:
    """A Foxglove WebSocket server for a live view.

    Parameters
    ----------
    host : str
        The address served (default the loopback only).
    port : int
        The port (0: any free one; :attr:`port` says which).
    distro : str
        The ROS 2 message definitions (``"jazzy"`` or ``"humble"``).

    Attributes
    ----------
    port : int
        The port served.
    sent : dict of str to int
        Messages sent per topic.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, distro: str = "jazzy"):
        if not isinstance(host, str) or not host:
            raise InvalidInputError(f"FoxgloveSink: host must be an address, got {host!r}")
        port = int(v.real(port, "FoxgloveSink: port", nonnegative=True))
        self.codec = codec(distro)
        self.context = foxglove.Context()
        self.server = foxglove.start_server(name="qpformation", host=host, port=port,
                                            context=self.context)
        self.port = int(self.server.port)
        self.channels: dict[str, Any] = {}
        self.sent: dict[str, int] = {}

    def write(self, messages: Iterable[Message]) -> None:
        """Send messages (a channel is advertised with a topic's first message)."""
        for topic, msgtype, stamp, value in messages:
            channel = self.channels.get(topic)
            if channel is None:
                text, _ = self.codec.definition(msgtype)
                schema = foxglove.Schema(name=msgtype, encoding="ros2msg", data=text.encode())
                channel = self.channels[topic] = foxglove.Channel(
                    topic, schema=schema, message_encoding="cdr", context=self.context)
            channel.log(self.codec.serialize(msgtype, value), log_time=stamp)
            self.sent[topic] = self.sent.get(topic, 0) + 1

    def close(self) -> None:
        """Stop the server."""
        for channel in self.channels.values():
            channel.close()
        self.server.stop()
