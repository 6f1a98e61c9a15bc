"""Recorded robots as a run: a bag or MCAP file of poses read into a :class:`SimResult`.

:func:`read_run` takes the robots' poses (``PoseStamped``, ``PoseWithCovarianceStamped``
or ``Odometry``) from the topics of :mod:`.topics` or from a mapping the caller gives,
on the recording's own clock (the messages' header stamps), and makes of them a
:class:`~qpformation.SimResult` that :func:`qpformation.metrics.summary` and the
figures accept: the constraint values and modes are those of the scenario's graphs
on the recorded positions, the velocities the recorded ones or the positions'
differences. :func:`replay_scenario` starts a scenario where a recording starts.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from .._validate import checked_arguments
from ..errors import InvalidTypeError, RecordingError
from ..model.modes import classify
from ..model.scenario import Scenario
from ..sim.result import SimResult
from .messages import FORMAT, yaw
from .topics import PREFIX, robot_of, robot_topic

__all__ = ["POSE_TYPES", "read_run", "replay_scenario"]

FloatArray = NDArray[np.float64]

POSE_TYPES = {"geometry_msgs/msg/PoseStamped": lambda m: m.pose,
              "geometry_msgs/msg/PoseWithCovarianceStamped": lambda m: m.pose.pose,
              "nav_msgs/msg/Odometry": lambda m: m.pose.pose}
"""The message types a robot's pose is read from, and where each keeps its pose."""

_TWIST_TYPES = {"geometry_msgs/msg/TwistStamped": lambda m: m.twist}
_META = f"{PREFIX}/metadata"


def _stamp(msg: Any, logged: int) -> int:
    """A message's header stamp [ns], or its log time for a message without a header."""
    header = getattr(msg, "header", None)
    if header is None:
        return int(logged)
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _seconds(ns: Any) -> str:
    """A stamp [ns] as exact seconds, ``S.NNNNNNNNN``."""
    return f"{int(ns) // 1_000_000_000}.{int(ns) % 1_000_000_000:09d}"


class _Recording:
    """The topics of one recording and what they hold, read once."""

    def __init__(self, path: Path):
        from . import rosbag2_  # the ros extra, loaded when used

        self.path = path
        self._io = rosbag2_
        self.types = rosbag2_.topic_types(path)
        self.doc: dict[str, Any] | None = None
        if self.types.get(_META) == "std_msgs/msg/String":
            for _, _, msg in rosbag2_.read_messages(path, [_META]):
                doc = json.loads(msg.data)
                if isinstance(doc, dict) and doc.get("format") == FORMAT:
                    self.doc = doc
                break

    def fail(self, message: str, missing: tuple[str, ...] = ()) -> RecordingError:
        return RecordingError(f"{self.path}: {message}", str(self.path), missing,
                              tuple(sorted(self.types)))

    def series(self, topics: Mapping[str, str], get: Mapping[str, Any]
               ) -> dict[str, tuple[NDArray[np.int64], list[Any]]]:
        """Stamps [ns] and the values ``get[type](msg)`` of each topic, checked in order."""
        stamps: dict[str, list[int]] = {t: [] for t in topics.values()}
        values: dict[str, list[Any]] = {t: [] for t in topics.values()}
        for topic, logged, msg in self._io.read_messages(self.path, list(stamps)):
            stamps[topic].append(_stamp(msg, logged))
            values[topic].append(get[self.types[topic]](msg))
        out = {}
        for topic, st in stamps.items():
            a = np.asarray(st, dtype=np.int64)
            if not len(a):
                raise self.fail(f"topic {topic} has no messages")
            bad = np.flatnonzero(np.diff(a) <= 0)
            if len(bad):
                k = int(bad[0])
                raise self.fail(f"topic {topic}: timestamps out of order: message {k + 1} is "
                                f"stamped {_seconds(a[k + 1])} s, not after message {k}'s "
                                f"{_seconds(a[k])} s")
            out[topic] = (a, values[topic])
        return out


def _robots(rec: _Recording, scenario: Scenario | None,
            topics: Mapping[str, str] | None) -> tuple[tuple[str, ...], dict[str, str]]:
    """The robots to read and the pose topic of each."""
    if scenario is not None:
        robots = tuple(scenario.robots)
    elif rec.doc is not None:
        robots = tuple(rec.doc["robots"])
    elif topics is not None:
        robots = tuple(topics)
    else:
        robots = tuple(sorted(r for t in rec.types if (r := robot_of(t)) is not None))
        if not robots:
            raise rec.fail(f"holds no {PREFIX}/<robot>/pose topic; give the robots' pose "
                           "topics (topics={robot: topic})", (f"{PREFIX}/<robot>/pose",))
    if topics is None:
        return robots, {r: robot_topic("pose", r) for r in robots}
    if not isinstance(topics, Mapping):
        raise InvalidTypeError(f"read_run: topics must map robot names to topics, got "
                               f"{type(topics).__name__}")
    unknown = [r for r in topics if r not in robots]
    if unknown:
        raise rec.fail(f"the mapping names robot {unknown[0]!r}, which is not one of the "
                       f"robots {list(robots)}", (str(unknown[0]),))
    missing = [r for r in robots if r not in topics]
    if missing:
        raise rec.fail(f"robot{'s' if len(missing) > 1 else ''} "
                       f"{', '.join(map(repr, missing))} of the "
                       f"{'scenario' if scenario is not None else 'recording'} "
                       f"{'are' if len(missing) > 1 else 'is'} missing from the mapping "
                       f"{dict(topics)}; map every robot to its pose topic", tuple(missing))
    return robots, {r: str(topics[r]) for r in robots}


def _time_base(series: dict[str, Any], dt: float | None, default: float | None,
               rec: _Recording) -> tuple[NDArray[np.int64], bool]:
    """The samples' stamps [ns]: the robots' own if they share them, else a grid of ``dt``."""
    stamps = [s for s, _ in series.values()]
    if all(len(s) == len(stamps[0]) and np.array_equal(s, stamps[0]) for s in stamps) \
            and dt is None:
        return stamps[0], False
    first = max(int(s[0]) for s in stamps)
    last = min(int(s[-1]) for s in stamps)
    if last < first:
        raise rec.fail("the robots' poses do not overlap in time (one robot's last pose is "
                       "before another's first)")
    if dt is None:
        dt = default
    if dt is None:
        dt = float(np.median(np.concatenate([np.diff(s) for s in stamps]) * 1e-9)) \
            if max(len(s) for s in stamps) > 1 else 1.0
    step = int(round(dt * 1e9))
    return np.arange(first, last + 1, max(step, 1), dtype=np.int64), True


def _interp(t: NDArray[np.int64], stamps: NDArray[np.int64], values: Any) -> FloatArray:
    x = (stamps - stamps[0]).astype(float)
    a = np.asarray(values, dtype=float)
    at = (t - stamps[0]).astype(float)
    return np.stack([np.interp(at, x, a[:, j]) for j in range(a.shape[1])], axis=-1)


@checked_arguments
def read_run(path: str | os.PathLike[str], scenario: Scenario | None = None, *,
             topics: Mapping[str, str] | None = None, dt: float | None = None) -> SimResult:
    """A recording of robots' poses as a run.

    Parameters
    ----------
    path : str or Path
        A rosbag2 bag folder or an ``.mcap`` file (of this library's export, of
        ``ros2 bag record``, of anything that writes ROS 2 messages).
    scenario : Scenario, optional
        The formation and its constraints: the run's ``g`` and modes are computed on
        the recorded positions with its graphs. Without one, the recording must be
        this library's export (its metadata, constraint values and modes are read).
    topics : mapping of robot name to topic, optional
        Each robot's pose topic (default ``/qpformation/<robot>/pose``); it must name
        every robot.
    dt : float, optional
        Sample period [s] to resample the poses on (linear interpolation). Default:
        the robots' own stamps when they share them, else the scenario's ``dt`` (the
        median period of the poses without a scenario).

    Returns
    -------
    SimResult
        ``t`` [s] from the first sample; ``states`` are ``x, y, theta`` (the pose's
        heading); ``commands`` and ``velocities`` those recorded on
        ``/qpformation/<robot>/cmd_vel`` and ``/velocity`` if every robot has them,
        else the positions' differences; ``meta["recorded"]`` says where it came from.

    Raises
    ------
    RecordingError
        The file is not a recording, lacks a topic (the message names the missing ones
        and the topics found), a topic's stamps are out of order, the mapping misses a
        robot or names an unknown one, the poses do not overlap, or there is neither a
        scenario nor this library's metadata to judge the run by.

    Examples
    --------
    >>> import qpformation as qf
    >>> result = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> import numpy as np
    >>> from qpformation.ros import read_run
    >>> back = read_run(result.to_mcap(folder / "run.mcap"))
    >>> bool(np.allclose(back.positions, result.positions))
    True
    """
    if not isinstance(path, (str, os.PathLike)):
        raise InvalidTypeError(f"read_run takes a recording's path, got {path!r}")
    if scenario is not None and not isinstance(scenario, Scenario):
        raise InvalidTypeError(f"read_run: scenario must be a Scenario, got "
                               f"{type(scenario).__name__}")
    if dt is not None:
        dt = v.real(dt, "read_run: dt", positive=True)
    rec = _Recording(Path(path))
    robots, pose_topics = _robots(rec, scenario, topics)
    missing = tuple(t for t in pose_topics.values() if t not in rec.types)
    if missing:
        raise rec.fail(f"has no topic{'s' if len(missing) > 1 else ''} {', '.join(missing)}; "
                       f"it holds {', '.join(sorted(rec.types)) or 'no topics'}", missing)
    for r, t in pose_topics.items():
        if rec.types[t] not in POSE_TYPES:
            raise rec.fail(f"topic {t} (robot {r!r}) holds {rec.types[t]}, not a pose "
                           f"({', '.join(POSE_TYPES)})")
    if scenario is None and rec.doc is None:
        raise rec.fail("is not this library's export (no qpformation metadata): give the "
                       "scenario whose formation and constraints the robots ran")
    poses = rec.series(pose_topics, POSE_TYPES)
    stamps, resampled = _time_base(poses, dt, scenario.dt if scenario is not None else None,
                                   rec)
    T, n = len(stamps), len(robots)
    q = np.empty((T, n, 3))
    for i, r in enumerate(robots):
        st, ps = poses[pose_topics[r]]
        xyz = [(p.position.x, p.position.y, yaw(p.orientation)) for p in ps]
        arr = np.asarray(xyz, dtype=float)
        arr[:, 2] = np.unwrap(arr[:, 2])
        q[:, i] = _interp(stamps, st, arr)
    t = (stamps - stamps[0]) * 1e-9
    positions = np.ascontiguousarray(q[:, :, :2])
    velocities = _recorded_twists(rec, robots, "velocity", stamps)
    if velocities is None:
        velocities = np.zeros((T, n, 2))
        if T > 1:
            velocities[:-1] = np.diff(positions, axis=0) / np.diff(t)[:, None, None]
    commands = _recorded_twists(rec, robots, "cmd_vel", stamps)
    if commands is None:
        commands = velocities.copy()
    period = float(np.median(np.diff(t))) if T > 1 else (dt or 1.0)
    if scenario is not None:
        net = scenario.network
        g = np.array([net.constraint_values(p) for p in positions]).reshape(T, net.m)
        modes = np.array([classify(gk, net.delta, net.target, n)[0] for gk in g],
                         dtype=np.int8).reshape(T, n)
        if math.isclose(period, scenario.dt, rel_tol=1e-6):
            period = scenario.dt
        meta = _scenario_meta(scenario, period)
        labels, delta = tuple(c.label for c in net.constraints), net.delta.copy()
        faults = [f.to_dict() for f in scenario.faults]
    else:
        assert rec.doc is not None
        doc = rec.doc
        labels, delta = tuple(doc["constraint_labels"]), np.asarray(doc["delta"], dtype=float)
        g, modes = _recorded_arrays(rec, stamps, len(labels), n)
        meta = dict(doc["meta"])
        if resampled:
            meta["dt"] = period
        faults = list(doc["faults"])
    meta.update(state_names=["x", "y", "theta"], input_names=[],
                recorded={"path": str(path), "topics": pose_topics, "resampled": resampled,
                          "start": float(stamps[0] * 1e-9)})
    return SimResult(
        robots=robots, t=t, positions=positions, commands=commands, velocities=velocities,
        modes=modes, alpha=np.full((T, n), np.nan), constraint_values=g,
        constraint_labels=labels, delta=delta, speed_factor=np.ones((T, n)), states=q,
        inputs=np.zeros((T, n, 0)), limited=np.zeros((T, n), dtype=bool),
        control_time=np.zeros(T), info={}, faults=faults, meta=meta)


def _recorded_twists(rec: _Recording, robots: tuple[str, ...], kind: str,
                     stamps: NDArray[np.int64]) -> FloatArray | None:
    names = {r: robot_topic(kind, r) for r in robots}
    if not all(rec.types.get(t) in _TWIST_TYPES for t in names.values()):
        return None
    got = rec.series(names, _TWIST_TYPES)
    out = np.empty((len(stamps), len(robots), 2))
    for i, r in enumerate(robots):
        st, tw = got[names[r]]
        out[:, i] = _interp(stamps, st, [(w.linear.x, w.linear.y) for w in tw])
    return out


def _recorded_arrays(rec: _Recording, stamps: NDArray[np.int64], m: int, n: int
                     ) -> tuple[FloatArray, NDArray[np.int8]]:
    """``g`` (interpolated) and the modes (the last one at or before each sample)."""
    topics = {"g": f"{PREFIX}/constraints", "modes": f"{PREFIX}/modes"}
    want = {"std_msgs/msg/Float64MultiArray", "std_msgs/msg/Int8MultiArray"}
    missing = tuple(t for t in topics.values() if rec.types.get(t) not in want)
    if missing:
        raise rec.fail(f"has no topic{'s' if len(missing) > 1 else ''} {', '.join(missing)} "
                       f"of this library's export; it holds {', '.join(sorted(rec.types))}; "
                       "give the scenario to compute them", missing)
    got = rec.series(topics, {w: (lambda msg: np.asarray(msg.data)) for w in want})
    gs, gv = got[topics["g"]]
    ms, mv = got[topics["modes"]]
    g = _interp(stamps, gs, np.asarray(gv).reshape(len(gs), m)) if m else np.zeros((len(stamps), 0))
    rows = np.clip(np.searchsorted(ms, stamps, side="right") - 1, 0, len(ms) - 1)
    return g, np.asarray(mv, dtype=np.int8).reshape(len(ms), n)[rows]


def _scenario_meta(scenario: Scenario, dt: float) -> dict[str, Any]:
    net = scenario.network
    return {"dt": dt, "duration": scenario.duration, "scenario": scenario.to_dict(),
            "controller": {"name": "recorded", "class": "recording"}, "lead": net.lead,
            "leader": net.leader.tolist(), "offset": net.offset.tolist(),
            "goal": np.asarray(net.goal, dtype=float).reshape(-1, 2)[0].tolist(),
            "source": net.source.tolist(), "target": net.target.tolist(),
            "is_range": [type(c).__name__ == "RangeConstraint" for c in net.constraints],
            "seed": 0, "timing": {}}


@checked_arguments
def replay_scenario(recording: str | os.PathLike[str] | SimResult, scenario: Scenario, *,
                    topics: Mapping[str, str] | None = None) -> Scenario:
    """``scenario`` started where a recording starts: its robots' first positions and headings.

    Parameters
    ----------
    recording : str, Path or SimResult
        A bag folder or ``.mcap`` file (read with :func:`read_run`), or a run.
    scenario : Scenario
        The formation, constraints, model, faults and timing to run.
    topics : mapping of robot name to topic, optional
        As in :func:`read_run`.

    Returns
    -------
    Scenario
        A copy with ``initial`` (and ``headings``, for a model with a heading) from
        the recording's first sample.

    Examples
    --------
    >>> import qpformation as qf
    >>> result = qf.simulate(qf.scenarios.paper_line(duration=1.0), qf.ClosedFormSwitching())
    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> from qpformation.ros import replay_scenario
    >>> scenario = replay_scenario(result, qf.scenarios.paper_line(duration=1.0))
    >>> {r: tuple(round(v, 3) for v in p) for r, p in scenario.initial.items()}
    {'R1': (0.0, -0.0), 'R2': (0.0, -1.0), 'R3': (0.0, -2.0)}
    """
    if not isinstance(scenario, Scenario):
        raise InvalidTypeError(f"replay_scenario takes a Scenario, got "
                               f"{type(scenario).__name__}")
    run = recording if isinstance(recording, SimResult) else read_run(recording, scenario,
                                                                      topics=topics)
    missing = [r for r in scenario.robots if r not in run.robots]
    if missing:
        raise RecordingError(f"replay_scenario: the recording has no robot {missing[0]!r} of "
                             f"the scenario; it has {list(run.robots)}", missing=tuple(missing))
    rows = [run.robots.index(r) for r in scenario.robots]
    initial = {r: (float(run.positions[0, k, 0]), float(run.positions[0, k, 1]))
               for r, k in zip(scenario.robots, rows)}
    heads = run.headings
    headings = None
    if "theta" in scenario.robot.state_names and heads is not None:
        headings = {r: float(heads[0, k]) for r, k in zip(scenario.robots, rows)}
    return scenario.replace(initial=initial, headings=headings)
