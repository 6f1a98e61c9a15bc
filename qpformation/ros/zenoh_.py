"""ROS 2 messages over zenoh (``eclipse-zenoh``, the ``zenoh`` extra): a node without ROS 2.

:class:`ZenohNode` offers the part of rclpy's ``Node`` API that
:class:`~.node.FormationNode` uses, on a zenoh session: a topic is a key expression
named as ROS 2's ``rmw_zenoh`` names it (``<domain>/<topic>/<type>/<type hash>``,
e.g. ``0/qpformation/R1/pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_…``), each
message its CDR bytes. So the filter runs beside robots that speak zenoh, with no ROS
2 installation. Its messages carry no ``rmw_zenoh`` attachment (sequence number,
source time, publisher id) and the path has not been tried against ``rmw_zenoh``
itself: only between zenoh sessions of this library, on loopback, in its tests.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from .. import _validate as v
from ..errors import InvalidInputError, MissingExtraError
from .cdr_ import codec

try:
    import zenoh
except ImportError as exc:  # pragma: no cover - exercised without the extra
    raise MissingExtraError(f"the zenoh transport needs eclipse-zenoh ({exc.name} is "
                            "missing): pip install \"qpformation[zenoh]\"") from exc

__all__ = ["ZenohNode", "key_expr", "open_session"]


def key_expr(topic: str, msgtype: str, type_hash: str, domain: int = 0) -> str:
    """The key expression of a topic, as ``rmw_zenoh`` names it.

    Parameters
    ----------
    topic : str
        ``/qpformation/R1/pose``.
    msgtype : str
        ``geometry_msgs/msg/PoseStamped``.
    type_hash : str
        The type's ``RIHS01_…`` hash.
    domain : int
        The ROS domain id.
    """
    pkg, kind, name = msgtype.split("/")
    return f"{domain}/{topic.strip('/')}/{pkg}::{kind}::dds_::{name}_/{type_hash}"


def open_session(listen: Sequence[str] = (), connect: Sequence[str] = ()) -> Any:
    """A zenoh peer session on these endpoints only (no multicast scouting).

    Parameters
    ----------
    listen, connect : sequence of str
        Endpoints, e.g. ``["tcp/127.0.0.1:7447"]``.
    """
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


class _Clock:
    def now(self) -> Any:
        return self

    @property
    def nanoseconds(self) -> int:
        return time.time_ns()


class _Logger:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def warning(self, text: str) -> None:
        self.lines.append(text)


class ZenohNode:
    """rclpy's ``Node`` as far as :class:`~.node.FormationNode` uses it, on zenoh.

    Parameters
    ----------
    session : zenoh.Session
        An open session (:func:`open_session`).
    domain : int
        The ROS domain id of the key expressions.
    distro : str
        The ROS 2 message definitions (``"jazzy"`` or ``"humble"``).

    Attributes
    ----------
    timers : list of (float, callable)
        The timers made: period [s] and callback; :meth:`spin` runs them.
    """

    def __init__(self, session: Any, domain: int = 0, distro: str = "jazzy"):
        if isinstance(domain, bool) or not isinstance(domain, int) or not 0 <= domain <= 232:
            raise InvalidInputError(f"ZenohNode: domain must be a ROS domain id in [0, 232], "
                                    f"got {domain!r}")
        self.session, self.domain, self.codec = session, domain, codec(distro)
        self.timers: list[tuple[float, Callable[[], Any]]] = []
        self._clock, self._logger = _Clock(), _Logger()
        self._keep: list[Any] = []

    @property
    def types(self) -> dict[str, Any]:
        """The message classes :class:`~.node.FormationNode` needs (``rosbags``' own)."""
        return {k: self.codec.store.types[f"geometry_msgs/msg/{k}"]
                for k in ("PoseStamped", "Twist", "Vector3")}

    def key(self, msg_type: Any, topic: str) -> str:
        """The key expression of ``topic`` for messages of class ``msg_type``."""
        name = msg_type.__msgtype__
        return key_expr(topic, name, self.codec.store.hash_rihs01(name), self.domain)

    def create_subscription(self, msg_type: Any, topic: str, callback: Callable[[Any], Any],
                            qos: Any = 10) -> Any:
        """Call ``callback(message)`` for each message on ``topic``."""
        name = msg_type.__msgtype__

        def on_sample(sample: Any) -> None:
            callback(self.codec.deserialize(sample.payload.to_bytes(), name))

        sub = self.session.declare_subscriber(self.key(msg_type, topic), on_sample)
        self._keep.append(sub)
        return sub

    def create_publisher(self, msg_type: Any, topic: str, qos: Any = 10) -> Any:
        """A publisher whose ``publish(message)`` puts the message's CDR bytes."""
        name = msg_type.__msgtype__
        put = self.session.declare_publisher(self.key(msg_type, topic))
        self._keep.append(put)
        store = self.codec.store

        class Publisher:
            def publish(self, msg: Any) -> None:
                put.put(bytes(store.serialize_cdr(msg, name)))

        return Publisher()

    def create_timer(self, period: float, callback: Callable[[], Any]) -> Any:
        """Remember a timer; :meth:`spin` calls it every ``period`` [s]."""
        self.timers.append((v.real(period, "ZenohNode: timer period", positive=True),
                            callback))
        return self.timers[-1]

    def get_clock(self) -> Any:
        """The wall clock (``now().nanoseconds``)."""
        return self._clock

    def get_logger(self) -> Any:
        """A logger whose warnings are kept in ``lines``."""
        return self._logger

    def spin(self, stop: threading.Event) -> None:
        """Run the timers at their periods until ``stop`` is set."""
        due = [time.monotonic() + p for p, _ in self.timers]
        while not stop.is_set():
            now = time.monotonic()
            for i, (period, callback) in enumerate(self.timers):
                if now >= due[i]:
                    callback()
                    due[i] += period
            stop.wait(max(0.0, min(due, default=now + 0.1) - time.monotonic()))

    def close(self) -> None:
        """Undeclare the subscribers and publishers."""
        for entity in self._keep:
            entity.undeclare()
        self._keep.clear()
