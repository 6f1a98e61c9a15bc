"""The ``qpformation-ros`` command: :class:`~.node.FormationNode` on rclpy (ROS 2 itself).

``qpformation-ros EXPERIMENT [--controller LABEL] [--instance K] [--frame map|body]
[--max-age S]`` spins one node, ``qpformation``, for the team of an experiment's
scenario. rclpy is not on the package index: it comes with a ROS 2 installation
(``source /opt/ros/jazzy/setup.bash``). This command has not been run on ROS 2 in
this project; only the node's logic is tested (:mod:`.node`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

from ..controllers.qp_filter import QPSafetyFilter
from ..errors import MissingExtraError, QPFormationError
from ..experiment import load_experiment
from .node import FRAMES, FormationNode

__all__ = ["main", "parser"]


def parser() -> argparse.ArgumentParser:
    """The command's argument parser."""
    p = argparse.ArgumentParser(
        prog="qpformation-ros", description="The sampled QP filter as a ROS 2 node: "
        "subscribes to /qpformation/<robot>/pose (PoseStamped), publishes "
        "/qpformation/<robot>/cmd_vel (Twist) every dt of the experiment's scenario. "
        "Not run on ROS 2 by this project's tests.")
    p.add_argument("experiment", metavar="EXPERIMENT",
                   help="a shipped experiment's name or a TOML file: the team to control")
    p.add_argument("--controller", default=None,
                   help="a controller label of the experiment (default: the sampled QP "
                        "filter, qp-exact with safety = 'sampled')")
    p.add_argument("--instance", type=int, default=0, help="scenario instance of a sweep")
    p.add_argument("--frame", choices=FRAMES, default="map",
                   help="commands in the map frame (default) or the robot's (v, ω)")
    p.add_argument("--max-age", type=float, default=None, metavar="S",
                   help="oldest pose acted on [s] (default 2·dt); older stops the team")
    return p


def _rclpy() -> tuple[Any, Any, dict[str, Any]]:
    try:
        import rclpy
        from geometry_msgs.msg import PoseStamped, Twist, Vector3
        from rclpy.node import Node
    except ImportError as exc:
        raise MissingExtraError(f"qpformation-ros needs ROS 2's rclpy ({exc.name} is "
                                "missing): source a ROS 2 installation first, e.g. "
                                "source /opt/ros/jazzy/setup.bash") from exc
    return rclpy, Node, {"PoseStamped": PoseStamped, "Twist": Twist, "Vector3": Vector3}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``qpformation-ros``: 0, or 2 with a one-line error."""
    args = parser().parse_args(argv)
    try:
        experiment = load_experiment(args.experiment)
        scenario = experiment.scenario(args.instance)
        controller = (experiment.controller(args.controller).make()
                      if args.controller is not None
                      else QPSafetyFilter(gain=1.0, backend="exact", safety="sampled"))
        rclpy, node_class, types = _rclpy()
    except QPFormationError as exc:
        print(f"qpformation-ros: error: {exc}", file=sys.stderr)
        return 2
    rclpy.init()
    node = node_class("qpformation")
    try:
        FormationNode(node, scenario, controller, types=types, frame=args.frame,
                      max_age=args.max_age)
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
