"""A run as ROS 2 messages: plain nested dicts with the messages' own field names.

:class:`Layout` is what does not change along a run (robots, graphs, goal,
obstacles, metadata); :class:`Sample` one sample of it. :func:`sample_messages` and
:func:`latched_messages` turn them into ``(topic, msgtype, stamp [ns], message)``
tuples for any writer (a bag, an MCAP file, a live view); :func:`result_messages`
does a whole :class:`~qpformation.SimResult`. Fields a dict leaves out take the
message's defaults.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._version import __version__
from ..analysis.drawing import MODE_COLORS
from ..model.modes import Mode
from ..model.scenario import Scenario
from ..sim.result import SimResult
from .topics import FRAME, PREFIX, robot_topic, stamp_ns

__all__ = ["FORMAT", "Layout", "Message", "Sample", "latched_messages", "quaternion",
           "result_messages", "sample_messages", "yaw"]

FORMAT = "qpformation-run"
"""The ``format`` of the metadata document."""

Message = tuple[str, str, int, dict[str, Any]]
FloatArray = NDArray[np.float64]

_MARKER = {"ARROW": 0, "CUBE": 1, "SPHERE": 2, "CYLINDER": 3, "LINE_STRIP": 4,
           "LINE_LIST": 5, "TEXT_VIEW_FACING": 9}
_GREY = (0.6, 0.6, 0.6, 1.0)


def _rgba(hex_color: str, alpha: float = 1.0) -> dict[str, float]:
    h = hex_color.lstrip("#")
    r, g, b = (int(h[i:i + 2], 16) / 255.0 for i in (0, 2, 4))
    return {"r": r, "g": g, "b": b, "a": alpha}


_MODE_RGBA = {int(m): _rgba(c) for m, c in MODE_COLORS.items()}


def quaternion(theta: float) -> dict[str, float]:
    """The orientation of heading ``theta`` [rad] about ``z`` as a quaternion."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2.0), "w": math.cos(theta / 2.0)}


def yaw(q: Any) -> float:
    """The heading [rad] about ``z`` of a quaternion with fields ``x, y, z, w``."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def _header(ns: int) -> dict[str, Any]:
    return {"stamp": {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000},
            "frame_id": FRAME}


@dataclass(frozen=True)
class Layout:
    """What stays the same along a run.

    Attributes
    ----------
    robots : tuple of str
    leader : ndarray of int (n,)
        Row of each robot's leader (the lead's own row for the lead).
    lead : int
    source, target : ndarray of int (m,)
        Rows of each constraint edge's robots.
    delta : ndarray (m,)
        Thresholds ``δ`` [m²].
    labels : tuple of str
        Constraint labels.
    goal : ndarray (2,)
        The lead's goal [m].
    obstacles : tuple of ((x, y), radius)
        Obstacle disks [m]: the world's and those of obstacle constraints.
    bounds : ((x, y), radius) or None
        The world's boundary disk [m].
    metadata : dict
        The JSON document of the metadata topic.

    Examples
    --------
    >>> import qpformation as qf
    >>> result = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    >>> from qpformation.ros import Layout
    >>> layout = Layout.from_result(result)
    >>> layout.robots, layout.lead
    (('R1', 'R2', 'R3'), 0)
    """

    robots: tuple[str, ...]
    leader: NDArray[np.intp]
    lead: int
    source: NDArray[np.intp]
    target: NDArray[np.intp]
    delta: FloatArray
    labels: tuple[str, ...]
    goal: FloatArray
    obstacles: tuple[tuple[tuple[float, float], float], ...] = ()
    bounds: tuple[tuple[float, float], float] | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for r in self.robots:
            robot_topic("pose", r)                  # a name a topic can carry, or raise

    @classmethod
    def from_result(cls, result: SimResult, start: float = 0.0) -> Layout:
        """The layout of a run (``start``: the stamp of ``t = 0`` [s])."""
        doc = {"format": FORMAT, "format_version": 1, "frame": FRAME, "start": start,
               "robots": list(result.robots),
               "constraint_labels": list(result.constraint_labels),
               "delta": result.delta.tolist(), "faults": result.faults, "meta": result.meta}
        return cls._make(result.robots, result.leader, result.lead, result.source,
                         result.target, result.delta, result.constraint_labels, result.goal,
                         result.meta.get("scenario", {}), doc)

    @classmethod
    def from_scenario(cls, scenario: Scenario, meta: Mapping[str, Any] | None = None,
                      start: float = 0.0) -> Layout:
        """The layout of a run of ``scenario`` (``meta``: more metadata to publish)."""
        net = scenario.network
        labels = tuple(c.label for c in net.constraints)
        doc = {"format": FORMAT, "format_version": 1, "frame": FRAME, "start": start,
               "robots": list(net.robots), "constraint_labels": list(labels),
               "delta": net.delta.tolist(), "faults": [f.to_dict() for f in scenario.faults],
               "meta": {"version": __version__, "dt": scenario.dt,
                        "scenario": scenario.to_dict(), **(meta or {})}}
        return cls._make(net.robots, net.leader, net.lead, net.source, net.target, net.delta,
                         labels, np.asarray(net.goal, dtype=float).reshape(-1, 2)[0],
                         doc["meta"]["scenario"], doc)

    @classmethod
    def _make(cls, robots: Sequence[str], leader: Any, lead: int, source: Any, target: Any,
              delta: Any, labels: Sequence[str], goal: Any, scen: Mapping[str, Any],
              doc: dict[str, Any]) -> Layout:
        disks: dict[tuple[float, float, float], None] = {}
        world = scen.get("world") or {}
        for c, r in world.get("obstacles", []):
            disks[(float(c[0]), float(c[1]), float(r))] = None
        for c in scen.get("constraints", []):
            if c.get("type") == "ObstacleConstraint":
                disks[(float(c["center"][0]), float(c["center"][1]), float(c["radius"]))] = None
        bounds = None
        if world.get("bounds"):
            (bc, br) = world["bounds"]
            bounds = ((float(bc[0]), float(bc[1])), float(br))
        return cls(tuple(robots), np.asarray(leader, dtype=np.intp), int(lead),
                   np.asarray(source, dtype=np.intp), np.asarray(target, dtype=np.intp),
                   np.asarray(delta, dtype=float), tuple(labels),
                   np.asarray(goal, dtype=float), tuple(((x, y), r) for x, y, r in disks),
                   bounds, doc)


@dataclass(frozen=True)
class Sample:
    """One sample of a run.

    Attributes
    ----------
    t : float
        Time [s].
    positions : ndarray (n, 2)
        Reference points [m].
    commands, velocities : ndarray (n, 2)
        Commanded and applied velocities [m/s].
    modes : ndarray of int (n,)
        :class:`~qpformation.Mode` values.
    g : ndarray (m,)
        Constraint values [m²].
    headings : ndarray (n,) or None
        Headings [rad] (None: point robots).

    Examples
    --------
    >>> import qpformation as qf
    >>> result = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    >>> from qpformation.ros import Layout, Sample, sample_messages
    >>> s = Sample(float(result.t[0]), result.positions[0], result.commands[0],
    ...            result.velocities[0], result.modes[0], result.constraint_values[0], None)
    >>> len(sample_messages(Layout.from_result(result), s)) > 0
    True
    """

    t: float
    positions: FloatArray
    commands: FloatArray
    velocities: FloatArray
    modes: NDArray[Any]
    g: FloatArray
    headings: FloatArray | None = None


def _marker(ns: str, ident: int, kind: str, stamp: int, xy: Any = (0.0, 0.0),
            scale: Sequence[float] = (1.0, 1.0, 1.0), color: Any = _GREY, z: float = 0.0,
            **more: Any) -> dict[str, Any]:
    rgba = color if isinstance(color, dict) else dict(zip("rgba", color))
    return {"header": _header(stamp), "ns": ns, "id": ident, "type": _MARKER[kind],
            "action": 0,
            "pose": {"position": {"x": float(xy[0]), "y": float(xy[1]), "z": z},
                     "orientation": {"w": 1.0}},
            "scale": dict(zip("xyz", map(float, scale))), "color": rgba, **more}


def _point(xy: Any) -> dict[str, float]:
    return {"x": float(xy[0]), "y": float(xy[1]), "z": 0.0}


def _edge_state(g: float, delta: float) -> int:
    """An edge's own state as a mode: UNSAFE at ``g ≥ 0``, CRITICAL at ``g ≥ δ``."""
    return int(Mode.UNSAFE if g >= 0 else Mode.CRITICAL if g >= delta else Mode.SAFE)


def _markers(layout: Layout, s: Sample, stamp: int) -> dict[str, Any]:
    q = s.positions
    out = []
    for i, r in enumerate(layout.robots):
        out.append(_marker("robots", i, "SPHERE", stamp, q[i], (0.15, 0.15, 0.15),
                           _MODE_RGBA[int(s.modes[i])]))
        out.append(_marker("names", i, "TEXT_VIEW_FACING", stamp, q[i], (0.0, 0.0, 0.15),
                           (1.0, 1.0, 1.0, 1.0), z=0.25, text=r))
    lines: list[dict[str, float]] = []
    for i, j in enumerate(layout.leader):
        if i != layout.lead:
            lines += [_point(q[j]), _point(q[i])]
    out.append(_marker("formation", 0, "LINE_LIST", stamp, scale=(0.02, 0.0, 0.0),
                       points=lines))
    pts, colors = [], []
    for e, (a, b) in enumerate(zip(layout.source, layout.target)):
        rgba = _MODE_RGBA[_edge_state(float(s.g[e]), float(layout.delta[e]))]
        mid = q[b] if a == b else (q[a] + q[b]) / 2.0
        if a != b:
            pts += [_point(q[a]), _point(q[b])]
            colors += [rgba, rgba]
        out.append(_marker("g", e, "TEXT_VIEW_FACING", stamp, mid, (0.0, 0.0, 0.1), rgba,
                           z=0.1, text=f"{layout.labels[e]}: g = {float(s.g[e]):.3f}"))
    out.append(_marker("constraints", 0, "LINE_LIST", stamp, scale=(0.03, 0.0, 0.0),
                       points=pts, colors=colors))
    return {"markers": out}


def _twist(stamp: int, v: FloatArray) -> dict[str, Any]:
    return {"header": _header(stamp),
            "twist": {"linear": {"x": float(v[0]), "y": float(v[1])}}}


def sample_messages(layout: Layout, s: Sample, start: float = 0.0) -> list[Message]:
    """The messages of one sample, stamped ``start + s.t`` [s].

    Examples
    --------
    >>> import qpformation as qf
    >>> result = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    >>> from qpformation.ros import Layout, Sample, sample_messages
    >>> s = Sample(float(result.t[0]), result.positions[0], result.commands[0],
    ...            result.velocities[0], result.modes[0], result.constraint_values[0], None)
    >>> len(sample_messages(Layout.from_result(result), s)) > 0
    True
    """
    stamp = stamp_ns(start + s.t)
    out: list[Message] = []
    for i, r in enumerate(layout.robots):
        theta = 0.0 if s.headings is None else float(s.headings[i])
        pose = {"header": _header(stamp),
                "pose": {"position": _point(s.positions[i]), "orientation": quaternion(theta)}}
        out.append((robot_topic("pose", r), "geometry_msgs/msg/PoseStamped", stamp, pose))
        out.append((robot_topic("cmd_vel", r), "geometry_msgs/msg/TwistStamped", stamp,
                    _twist(stamp, s.commands[i])))
        out.append((robot_topic("velocity", r), "geometry_msgs/msg/TwistStamped", stamp,
                    _twist(stamp, s.velocities[i])))
    m, n = len(layout.labels), len(layout.robots)
    out.append((f"{PREFIX}/constraints", "std_msgs/msg/Float64MultiArray", stamp,
                {"layout": {"dim": [{"label": "constraints", "size": m, "stride": m}]},
                 "data": np.asarray(s.g, dtype=np.float64)}))
    out.append((f"{PREFIX}/modes", "std_msgs/msg/Int8MultiArray", stamp,
                {"layout": {"dim": [{"label": "robots", "size": n, "stride": n}]},
                 "data": np.asarray(s.modes, dtype=np.int8)}))
    out.append((f"{PREFIX}/markers", "visualization_msgs/msg/MarkerArray", stamp,
                _markers(layout, s, stamp)))
    return out


def latched_messages(layout: Layout, start: float = 0.0) -> list[Message]:
    """The world's markers and the metadata, stamped ``start`` [s].

    Examples
    --------
    >>> import qpformation as qf
    >>> result = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    >>> from qpformation.ros import Layout, latched_messages
    >>> messages = latched_messages(Layout.from_result(result))
    >>> sorted({m[0] for m in messages})
    ['/qpformation/metadata', '/qpformation/world']
    """
    stamp = stamp_ns(start)
    gold = _rgba("#ffd700")
    world = [_marker("goal", 0, "CYLINDER", stamp, layout.goal, (0.2, 0.2, 0.02), gold),
             _marker("goal", 1, "TEXT_VIEW_FACING", stamp, layout.goal, (0.0, 0.0, 0.15), gold,
                     z=0.2, text="goal")]
    for k, (c, r) in enumerate(layout.obstacles):
        world.append(_marker("obstacles", k, "CYLINDER", stamp, c, (2 * r, 2 * r, 0.3),
                             (0.55, 0.55, 0.55, 0.8), z=0.15))
    if layout.bounds is not None:
        (c, r) = layout.bounds
        ring = [_point((c[0] + r * math.cos(a), c[1] + r * math.sin(a)))
                for a in np.linspace(0.0, 2 * math.pi, 73)]
        world.append(_marker("bounds", 0, "LINE_STRIP", stamp, scale=(0.03, 0.0, 0.0),
                             color=(0.3, 0.3, 0.3, 1.0), points=ring))
    doc = json.dumps(layout.metadata, allow_nan=True, default=_jsonable)
    return [(f"{PREFIX}/world", "visualization_msgs/msg/MarkerArray", stamp, {"markers": world}),
            (f"{PREFIX}/metadata", "std_msgs/msg/String", stamp, {"data": doc})]


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"not JSON-able: {obj!r}")


def result_messages(result: SimResult, start: float = 0.0) -> Iterator[Message]:
    """Every message of a run in time order: the latched ones, then each sample's.

    Examples
    --------
    >>> import qpformation as qf
    >>> result = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    >>> from qpformation.ros import result_messages
    >>> messages = list(result_messages(result))
    >>> len({m[0] for m in messages})                    # topics
    14
    """
    layout = Layout.from_result(result, start)
    yield from latched_messages(layout, start)
    for k in range(len(result.t)):
        yield from sample_messages(layout, _sample(result, k), start)


def _sample(result: SimResult, k: int) -> Sample:
    h = result.headings
    return Sample(float(result.t[k]), result.positions[k], result.commands[k],
                  result.velocities[k], result.modes[k], result.constraint_values[k],
                  None if h is None else h[k])
