"""ROS 2 messages in CDR through ``rosbags`` (the ``ros`` extra): types, definitions, bytes.

:class:`Codec` holds the message types of one ROS 2 distribution (``rosbags``'
type store), builds messages from the plain dicts of :mod:`.messages` (fields left
out take their defaults), serialises them to CDR, gives each type's definition text
and hash for a file's schema, and reads CDR back.
"""

from __future__ import annotations

import io
from collections.abc import Mapping
from functools import lru_cache
from typing import Any

import numpy as np

from ..errors import InvalidInputError, MissingExtraError

try:
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )
    from rosbags.rosbag2.metadata import dump_qos_v9
    from rosbags.typesys import Stores, get_typestore
    from rosbags.typesys.base import Nodetype
    from ruamel.yaml import YAML
except ImportError as exc:  # pragma: no cover - exercised without the extra
    raise MissingExtraError(f"ROS 2 messages need rosbags ({exc.name} is missing): "
                            "pip install \"qpformation[ros]\"") from exc

__all__ = ["DISTROS", "LATCHED", "Codec", "codec", "qos_yaml"]

DISTROS = {"jazzy": Stores.ROS2_JAZZY, "humble": Stores.ROS2_HUMBLE}
"""The ROS 2 distributions whose message definitions a file can be written with."""

_BASE_DEFAULT = {"string": "", "bool": False, "float32": 0.0, "float64": 0.0}
_NUMPY = {"bool": np.bool_, "int8": np.int8, "uint8": np.uint8, "byte": np.uint8,
          "char": np.uint8, "int16": np.int16, "uint16": np.uint16, "int32": np.int32,
          "uint32": np.uint32, "int64": np.int64, "uint64": np.uint64,
          "float32": np.float32, "float64": np.float64}


class Codec:
    """The message types of one ROS 2 distribution.

    Parameters
    ----------
    distro : str
        ``"jazzy"`` or ``"humble"`` (:data:`DISTROS`).
    """

    def __init__(self, distro: str = "jazzy"):
        if distro not in DISTROS:
            raise InvalidInputError(f"ROS 2 distribution {distro!r} is not one messages are "
                                    f"written for; choose one of {sorted(DISTROS)}")
        self.distro = distro
        self.store = get_typestore(DISTROS[distro])

    def build(self, msgtype: str, value: Mapping[str, Any]) -> Any:
        """The message of type ``msgtype`` whose fields ``value`` gives (the rest defaults)."""
        _, fields = self.store.fielddefs[msgtype]
        kw = {name: self._field(kind, spec, value.get(name)) for name, (kind, spec) in fields}
        return self.store.types[msgtype](**kw)

    def _field(self, kind: Any, spec: Any, value: Any) -> Any:
        if kind == Nodetype.NAME:
            return self.build(spec, value or {})
        if kind == Nodetype.BASE:
            if value is not None:
                return value
            return _BASE_DEFAULT.get(spec[0], 0)
        sub, size = spec
        if sub[0] == Nodetype.BASE and sub[1][0] in _NUMPY:
            arr: Any = np.asarray([] if value is None else value, dtype=_NUMPY[sub[1][0]])
            if kind == Nodetype.ARRAY and value is None:
                arr = np.zeros(size, dtype=_NUMPY[sub[1][0]])
            return arr
        items = list(value or [])
        if kind == Nodetype.ARRAY and not items:
            items = [None] * size
        return [self._field(sub[0], sub[1], x) for x in items]

    def serialize(self, msgtype: str, value: Mapping[str, Any]) -> bytes:
        """CDR bytes (little endian) of the message ``value`` of type ``msgtype``."""
        return bytes(self.store.serialize_cdr(self.build(msgtype, value), msgtype))

    def deserialize(self, data: bytes, msgtype: str) -> Any:
        """The message of type ``msgtype`` in CDR bytes ``data``."""
        return self.store.deserialize_cdr(data, msgtype)

    def definition(self, msgtype: str) -> tuple[str, str]:
        """The ``ros2msg`` definition text of ``msgtype`` (with its dependencies) and its hash."""
        return (self.store.generate_msgdef(msgtype, ros_version=2)[0],
                self.store.hash_rihs01(msgtype))


@lru_cache(maxsize=4)
def codec(distro: str = "jazzy") -> Codec:
    """The (shared) :class:`Codec` of ``distro``."""
    return Codec(distro)


_NEVER = QosTime(0, 0)
LATCHED = Qos(QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
              _NEVER, _NEVER, QosLiveliness.AUTOMATIC, _NEVER, False)
"""The QoS a latched topic is offered with: ``transient_local``, depth 1."""


def qos_yaml(profiles: list[Any]) -> str:
    """QoS profiles as rosbag2 (format 9) writes them in a channel's ``offered_qos_profiles``."""
    stream = io.StringIO()
    yaml = YAML(typ="safe")
    yaml.default_flow_style = False
    yaml.dump(dump_qos_v9(profiles), stream)
    return stream.getvalue().strip()
