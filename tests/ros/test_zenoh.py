"""The node over zenoh on loopback: poses in, filtered commands out, between two sessions."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest
from support.rosmsgs import pose

import qpformation as qf
from qpformation.errors import QPFormationError
from qpformation.ros.node import FormationNode, twist_of
from qpformation.ros.zenoh_ import ZenohNode, key_expr, open_session


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait(condition, seconds=10.0):
    """Poll until ``condition()`` (bounded; the test fails if it never holds)."""
    end = time.monotonic() + seconds
    while not condition() and time.monotonic() < end:
        time.sleep(0.01)
    return condition()


def test_key_expressions_are_named_as_rmw_zenoh_names_them():
    assert key_expr("/qpformation/R1/pose", "geometry_msgs/msg/PoseStamped", "RIHS01_ab", 3) \
        == "3/qpformation/R1/pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_ab"
    with pytest.raises(QPFormationError, match="domain must be a ROS domain id"):
        ZenohNode(object(), domain=300)


def test_the_filter_node_over_zenoh_answers_the_robots_poses_with_commands():
    scenario = qf.scenarios.paper_line()
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    filter_side = open_session(listen=[endpoint])
    robot_side = open_session(connect=[endpoint])
    node_t = ZenohNode(filter_side)
    robots = ZenohNode(robot_side)
    try:
        node = FormationNode(node_t, scenario, types=node_t.types)
        got = {}
        for r in scenario.robots:
            robots.create_subscription(robots.types["Twist"], f"/qpformation/{r}/cmd_vel",
                                       lambda msg, r=r: got.__setitem__(r, msg))
        pubs = {r: robots.create_publisher(robots.types["PoseStamped"],
                                           f"/qpformation/{r}/pose") for r in scenario.robots}
        q = scenario.initial_positions()
        stamp = time.time_ns()

        def send():
            for i, r in enumerate(scenario.robots):
                pubs[r].publish(pose(stamp, float(q[i, 0]), float(q[i, 1])))
            return len(node._latest.poses) == 3

        assert _wait(send), "the filter node never received the robots' poses"
        node.max_age = 60.0                       # the test's pauses are not the robots' age
        tick = node_t.timers[0][1]
        out = tick()
        assert out.status == "ok"
        assert _wait(lambda: len(got) == 3), "the robots never received their commands"
        ref = qf.QPSafetyFilter(gain=1.0, backend="exact", safety="sampled")
        ref.reset(scenario.network, scenario.dt)
        want = ref.compute(scenario.network,
                           qf.controllers.perfect_views(scenario.network, q)).u
        np.testing.assert_allclose([[got[r].linear.x, got[r].linear.y]
                                    for r in scenario.robots], want, rtol=0, atol=1e-12)
        assert node_t.timers[0][0] == scenario.dt
    finally:
        node_t.close()
        robots.close()
        filter_side.close()
        robot_side.close()


def test_spin_runs_the_timers_until_stopped():
    session = open_session(listen=[f"tcp/127.0.0.1:{_free_port()}"])
    try:
        node = ZenohNode(session)
        calls = []
        node.create_timer(0.01, lambda: calls.append(1))
        stop = threading.Event()
        worker = threading.Thread(target=node.spin, args=(stop,))
        worker.start()
        assert _wait(lambda: len(calls) >= 3)
        stop.set()
        worker.join(timeout=10)
        assert not worker.is_alive()
    finally:
        session.close()


def test_nominal_twists_over_zenoh_reach_the_filter():
    scenario = qf.scenarios.paper_line()
    endpoint = f"tcp/127.0.0.1:{_free_port()}"
    a, b = open_session(listen=[endpoint]), open_session(connect=[endpoint])
    try:
        side = ZenohNode(a)
        node = FormationNode(side, scenario, types=side.types)
        other = ZenohNode(b)
        pub = other.create_publisher(other.types["Twist"], "/qpformation/R2/nominal")
        assert _wait(lambda: (pub.publish(twist_of(other.types, (0.05, 0.0))),
                              1 in node._latest.nominal)[1])
        assert node._latest.nominal[1][:2] == (0.05, 0.0)
    finally:
        a.close()
        b.close()
