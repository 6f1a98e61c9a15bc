"""The topics, message types, frame and clock of a run as ROS 2 sees it.

Every topic sits under :data:`PREFIX`; each robot has its own three, named after it.
Stamps are the simulation clock: sample ``t`` [s] of a run is stamped
``start + t`` [s] (``start`` = 0 unless the exporter is given one), in integer
nanoseconds.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..errors import InvalidInputError

__all__ = ["FRAME", "PREFIX", "TOPICS", "Topic", "robot_of", "robot_topic",
           "stamp_ns", "stamp_seconds"]

PREFIX = "/qpformation"
"""The namespace of every topic."""

FRAME = "map"
"""The frame of every pose, velocity and marker: the run's fixed world frame."""


@dataclass(frozen=True)
class Topic:
    """One topic of an exported run.

    Attributes
    ----------
    name : str
        Topic name; ``{robot}`` stands for the robot's name in a per-robot topic.
    msgtype : str
        ROS 2 message type (``package/msg/Name``).
    what : str
        What each message holds, with its units.
    latched : bool
        Published once, at the first sample, with ``transient_local`` durability
        (a late subscriber still receives it).

    Examples
    --------
    >>> from qpformation.ros import TOPICS, Topic
    >>> isinstance(TOPICS[0], Topic), TOPICS[0].name, TOPICS[0].msgtype
    (True, '/qpformation/{robot}/pose', 'geometry_msgs/msg/PoseStamped')
    """

    name: str
    msgtype: str
    what: str
    latched: bool = False


TOPICS: tuple[Topic, ...] = (
    Topic(f"{PREFIX}/{{robot}}/pose", "geometry_msgs/msg/PoseStamped",
          "the robot's reference point [m]; its heading as the orientation (identity for "
          "a point robot)"),
    Topic(f"{PREFIX}/{{robot}}/cmd_vel", "geometry_msgs/msg/TwistStamped",
          "the controller's command [m/s] (linear.x, linear.y, in the map frame)"),
    Topic(f"{PREFIX}/{{robot}}/velocity", "geometry_msgs/msg/TwistStamped",
          "the velocity applied over the sample's period [m/s] (limits and faults in "
          "force; zero at the last sample)"),
    Topic(f"{PREFIX}/constraints", "std_msgs/msg/Float64MultiArray",
          "g of every constraint edge [m²], in the order of the metadata's "
          "constraint_labels"),
    Topic(f"{PREFIX}/modes", "std_msgs/msg/Int8MultiArray",
          "each robot's mode (0 SAFE, 1 CRITICAL, 2 UNSAFE), in the metadata's robot order"),
    Topic(f"{PREFIX}/markers", "visualization_msgs/msg/MarkerArray",
          "robots coloured by mode, the formation's edges, the constraint edges coloured "
          "by their state with g as a label"),
    Topic(f"{PREFIX}/world", "visualization_msgs/msg/MarkerArray",
          "the goal, the obstacles and the world's boundary", latched=True),
    Topic(f"{PREFIX}/metadata", "std_msgs/msg/String",
          "the run's metadata as JSON (robots, constraint labels, faults, scenario, "
          "controller, version)", latched=True),
)

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def robot_topic(kind: str, robot: str) -> str:
    """The topic of ``robot``: ``/qpformation/<robot>/<kind>``.

    Parameters
    ----------
    kind : str
        ``"pose"``, ``"cmd_vel"`` or ``"velocity"``.
    robot : str
        A robot's name: a letter, then letters, digits or underscores (a ROS 2 name).

    Raises
    ------
    InvalidInputError
        The robot's name cannot be part of a ROS 2 topic name.

    Examples
    --------
    >>> from qpformation.ros import robot_topic
    >>> robot_topic("pose", "R2")
    '/qpformation/R2/pose'
    """
    if not isinstance(robot, str) or not _NAME.match(robot):
        raise InvalidInputError(f"robot {robot!r} cannot name a ROS 2 topic: a name must be "
                                "a letter followed by letters, digits or underscores")
    return f"{PREFIX}/{robot}/{kind}"


def robot_of(topic: str, kind: str = "pose") -> str | None:
    """The robot of a ``/qpformation/<robot>/<kind>`` topic, or None for another topic."""
    head, _, rest = topic.partition(f"{PREFIX}/")
    if head or not rest.endswith(f"/{kind}"):
        return None
    robot = rest[: -len(kind) - 1]
    return robot if _NAME.match(robot) else None


def stamp_ns(seconds: float) -> int:
    """A time [s] as integer nanoseconds (rounded to the nearest)."""
    return int(round(seconds * 1e9))


def stamp_seconds(sec: int, nanosec: int) -> float:
    """A ``builtin_interfaces/Time`` as seconds [s]."""
    return sec + nanosec * 1e-9
