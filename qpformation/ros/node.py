"""The sampled filter as a ROS 2 node: poses in, filtered ``Twist`` commands out, per robot.

:class:`FormationNode` is the node's logic, written against the part of rclpy's
``Node`` API it uses (``create_subscription``, ``create_publisher``, ``create_timer``,
``get_clock().now().nanoseconds``, ``get_logger()``), so it runs on an rclpy node
(:mod:`.rclpy_`, the ``qpformation-ros`` command), on a zenoh session
(:mod:`.zenoh_`) or on a test's fake. Every period ``dt`` of the scenario it reads the
latest pose of every robot (``/qpformation/<robot>/pose``, ``PoseStamped``), computes
the team's commands with the controller (by default the sampled QP filter) and
publishes each robot's on ``/qpformation/<robot>/cmd_vel`` (``Twist``). A robot
whose pose is missing makes it wait (nothing published); a pose older than
``max_age`` stops the team (zero commands to every robot). Commands given on
``/qpformation/<robot>/nominal`` (``Twist``, map frame; every robot's, none older than
``max_age``) are filtered in place of the controller's own law, as
:class:`~qpformation.FormationEnv` does.

This node has not been run on ROS 2 in this project: rclpy cannot be installed here.
Its conversions and its timing are tested against a fake transport, and its
commands in closed loop with the simulator.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..controllers.base import Controller
from ..controllers.qp_filter import QPSafetyFilter
from ..errors import InvalidInputError, InvalidTypeError
from ..model.scenario import Scenario
from ..model.views import perfect_views
from .messages import yaw
from .topics import robot_topic

__all__ = ["FRAMES", "FormationNode", "Tick", "pose_of", "twist_of"]

FloatArray = NDArray[np.float64]
FRAMES = ("map", "body")
"""A command's frame: the map's (``linear.x, linear.y``) or the robot's (``linear.x``,
``angular.z`` of a model driven through a reference point)."""

QOS_DEPTH = 10


def pose_of(msg: Any) -> tuple[float, float, float, int]:
    """``(x [m], y [m], heading [rad], stamp [ns])`` of a ``PoseStamped`` (any library's)."""
    p, s = msg.pose, msg.header.stamp
    return (float(p.position.x), float(p.position.y), yaw(p.orientation),
            int(s.sec) * 1_000_000_000 + int(s.nanosec))


def twist_of(types: Mapping[str, Any], linear: tuple[float, float], turn: float = 0.0) -> Any:
    """A ``Twist`` of ``types["Twist"]`` and ``types["Vector3"]`` (rclpy's or rosbags')."""
    vec = types["Vector3"]
    return types["Twist"](linear=vec(x=float(linear[0]), y=float(linear[1]), z=0.0),
                          angular=vec(x=0.0, y=0.0, z=float(turn)))


@dataclass
class Tick:
    """What one period did.

    Attributes
    ----------
    t : float
        The node clock's time [s].
    status : str
        ``"ok"`` (commands published), ``"waiting"`` (a robot has no pose yet; nothing
        published) or ``"stale"`` (a pose older than ``max_age``; zeros published).
    commands : ndarray (n, 2) or None
        The commands published [m/s] (map frame).
    late : bool
        The period since the previous tick exceeded ``dt·(1 + late_tolerance)``.
    """

    t: float
    status: str
    commands: FloatArray | None = None
    late: bool = False


@dataclass
class _Latest:
    poses: dict[int, tuple[float, float, float, int]] = field(default_factory=dict)
    nominal: dict[int, tuple[float, float, int]] = field(default_factory=dict)


class FormationNode:
    """The controller of a scenario's team, on a node with rclpy's API.

    Parameters
    ----------
    node : object
        An ``rclpy.node.Node`` (or anything with the methods it uses).
    scenario : Scenario
        The team: robots, formation, constraints, robot model, ``dt``.
    controller : Controller, optional
        Default ``QPSafetyFilter(gain=1.0, backend="exact", safety="sampled")``.
    types : mapping of str to type
        The message classes ``"PoseStamped"``, ``"Twist"`` and ``"Vector3"`` (under
        rclpy, ``geometry_msgs.msg``'s).
    frame : str
        ``"map"`` or ``"body"`` (:data:`FRAMES`; body needs a model with a heading).
    max_age : float, optional
        Oldest pose [s] the node acts on (default ``2·dt``).
    late_tolerance : float
        A period longer than ``dt·(1 + late_tolerance)`` counts as late [dimensionless].

    Attributes
    ----------
    ticks, late, stale : int
        Periods run, periods that came late, periods that stopped the team.
    """

    def __init__(self, node: Any, scenario: Scenario, controller: Controller | None = None, *,
                 types: Mapping[str, Any], frame: str = "map", max_age: float | None = None,
                 late_tolerance: float = 0.5):
        if not isinstance(scenario, Scenario):
            raise InvalidTypeError(f"FormationNode takes a Scenario, got "
                                   f"{type(scenario).__name__}")
        missing = [k for k in ("PoseStamped", "Twist", "Vector3") if k not in types]
        if missing:
            raise InvalidInputError(f"FormationNode: types has no {missing[0]!r} message class")
        if frame not in FRAMES:
            raise InvalidInputError(f"FormationNode: frame {frame!r} is not one of {FRAMES}")
        if frame == "body" and not hasattr(scenario.robot, "linearise"):
            raise InvalidInputError(f"FormationNode: frame 'body' needs a robot model driven "
                                    f"through a reference point (Unicycle, CarLike), not "
                                    f"{type(scenario.robot).__name__}")
        self.node, self.scenario, self.types, self.frame = node, scenario, types, frame
        self.dt = scenario.dt
        self.max_age = self.dt * 2 if max_age is None else v.real(
            max_age, "FormationNode: max_age", positive=True)
        self.late_tolerance = v.real(late_tolerance, "FormationNode: late_tolerance",
                                     nonnegative=True)
        self.controller: Any = controller if controller is not None else QPSafetyFilter(
            gain=1.0, backend="exact", safety="sampled")
        net = scenario.network
        self.controller.reset(net, self.dt)
        self._latest = _Latest()
        self._previous: int | None = None
        self.ticks = self.late = self.stale = 0
        self.publishers = []
        for i, r in enumerate(net.robots):
            node.create_subscription(types["PoseStamped"], robot_topic("pose", r),
                                     self._pose_callback(i), QOS_DEPTH)
            node.create_subscription(types["Twist"], robot_topic("nominal", r),
                                     self._nominal_callback(i), QOS_DEPTH)
            self.publishers.append(node.create_publisher(types["Twist"],
                                                         robot_topic("cmd_vel", r), QOS_DEPTH))
        self.timer = node.create_timer(self.dt, self.tick)

    def _pose_callback(self, i: int) -> Any:
        def on_pose(msg: Any) -> None:
            self._latest.poses[i] = pose_of(msg)
        return on_pose

    def _nominal_callback(self, i: int) -> Any:
        def on_nominal(msg: Any) -> None:
            self._latest.nominal[i] = (float(msg.linear.x), float(msg.linear.y), self._now())
        return on_nominal

    def _now(self) -> int:
        return int(self.node.get_clock().now().nanoseconds)

    def tick(self) -> Tick:
        """One period: read the latest poses, compute and publish the commands."""
        now = self._now()
        self.ticks += 1
        late = (self._previous is not None
                and now - self._previous > self.dt * (1 + self.late_tolerance) * 1e9)
        self._previous = now
        self.late += int(late)
        net = self.scenario.network
        poses = self._latest.poses
        t = now * 1e-9
        if len(poses) < net.n:
            return Tick(t, "waiting", late=late)
        oldest = min(p[3] for p in poses.values())
        if now - oldest > self.max_age * 1e9:
            self.stale += 1
            zero = np.zeros((net.n, 2))
            self._publish(zero, np.zeros(net.n))
            r = net.robots[min(poses, key=lambda i: poses[i][3])]
            self.node.get_logger().warning(
                f"pose of {r} is {(now - oldest) * 1e-9:.3f} s old (max_age "
                f"{self.max_age:g} s): every robot stopped")
            return Tick(t, "stale", zero, late)
        q = np.array([poses[i][:2] for i in range(net.n)], dtype=float)
        theta = np.array([poses[i][2] for i in range(net.n)], dtype=float)
        turns = "theta" in self.scenario.robot.state_names
        views = perfect_views(net, q, t, headings=theta if turns else None)  # a car's cone
        nominal = None
        given = self._latest.nominal
        if len(given) == net.n and all(now - c[2] <= self.max_age * 1e9 for c in given.values()):
            nominal = np.array([given[i][:2] for i in range(net.n)], dtype=float)
        out = (self.controller.compute(net, views) if nominal is None
               else self.controller.compute(net, views, nominal=nominal))
        u = np.asarray(out.u, dtype=float)
        self._publish(u, theta)
        return Tick(t, "ok", u, late)

    def _publish(self, u: FloatArray, theta: FloatArray) -> None:
        if self.frame == "body":
            fwd, turn, _, _ = self.scenario.robot.linearise(theta, u)  # type: ignore[attr-defined]
            msgs = [twist_of(self.types, (float(a), 0.0), float(w)) for a, w in zip(fwd, turn)]
        else:
            msgs = [twist_of(self.types, (float(x), float(y))) for x, y in u]
        for pub, msg in zip(self.publishers, msgs):
            if not all(math.isfinite(c) for c in (msg.linear.x, msg.linear.y, msg.angular.z)):
                raise InvalidInputError("FormationNode: a command is not finite")
            pub.publish(msg)
