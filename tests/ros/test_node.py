"""The ROS 2 node's logic on a fake rclpy node: conversions, rate, timing, and the closed loop."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest
from support.rosmsgs import STORE, pose

import qpformation as qf
from qpformation.ros.node import FormationNode, pose_of, twist_of
from qpformation.ros.rclpy_ import main as ros_main

TYPES = {k: STORE.types[f"geometry_msgs/msg/{k}"] for k in ("PoseStamped", "Twist", "Vector3")}


class Clock:
    def __init__(self):
        self.nanoseconds = 0

    def now(self):
        return self


class FakeNode:
    """rclpy's Node as far as FormationNode uses it; messages go through CDR bytes."""

    def __init__(self):
        self.clock = Clock()
        self.subscriptions, self.published, self.timers, self.warnings = {}, {}, [], []

    def create_subscription(self, msg_type, topic, callback, qos):
        assert qos == 10
        self.subscriptions[topic] = (msg_type, callback)

    def create_publisher(self, msg_type, topic, qos):
        node = self

        class Publisher:
            def publish(self, msg):
                name = msg.__msgtype__
                node.published.setdefault(topic, []).append(
                    STORE.deserialize_cdr(STORE.serialize_cdr(msg, name), name))
        return Publisher()

    def create_timer(self, period, callback):
        self.timers.append((period, callback))

    def get_clock(self):
        return self.clock

    def get_logger(self):
        return self

    def warning(self, text):
        self.warnings.append(text)

    def deliver(self, topic, msg):
        name = msg.__msgtype__
        self.subscriptions[topic][1](STORE.deserialize_cdr(STORE.serialize_cdr(msg, name), name))

    def at(self, seconds):
        self.clock.nanoseconds = int(round(seconds * 1e9))
        return self.clock.nanoseconds


def send_poses(node, robots, q, ns, theta=None):
    for i, r in enumerate(robots):
        node.deliver(f"/qpformation/{r}/pose",
                     pose(ns, float(q[i, 0]), float(q[i, 1]),
                          0.0 if theta is None else float(theta[i])))


def commands(node, robots):
    return np.array([[m.linear.x, m.linear.y] for m in
                     (node.published[f"/qpformation/{r}/cmd_vel"][-1] for r in robots)])


def test_pose_and_twist_conversions():
    x, y, th, ns = pose_of(pose(1_700_000_000_250_000_000, 1.5, -2.0, 2.5))
    assert (x, y, ns) == (1.5, -2.0, 1_700_000_000_250_000_000) and th == pytest.approx(2.5)
    tw = twist_of(TYPES, (0.1, -0.2), 0.3)
    assert (tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.z) == (0.1, -0.2, 0.0, 0.3)


def test_the_node_subscribes_publishes_and_ticks_at_the_scenarios_period():
    scenario = qf.scenarios.paper_line()
    fake = FakeNode()
    FormationNode(fake, scenario, types=TYPES)
    robots = scenario.robots
    assert set(fake.subscriptions) == {f"/qpformation/{r}/{k}" for r in robots
                                       for k in ("pose", "nominal")}
    assert fake.timers[0][0] == scenario.dt and len(fake.timers) == 1


def test_in_closed_loop_with_the_simulator_it_drives_the_run_the_filter_drives():
    scenario = qf.scenarios.paper_line(duration=20.0)
    fake = FakeNode()
    node = FormationNode(fake, scenario, types=TYPES)
    tick = fake.timers[0][1]
    env = qf.FormationEnv(scenario)
    env.reset()
    while not env.done:
        ns = fake.at(env.t)
        send_poses(fake, scenario.robots, env.positions, ns)
        assert tick().status == "ok"
        env.step(commands(fake, scenario.robots))
    ours = env.result()
    theirs = qf.simulate(scenario, qf.QPSafetyFilter(gain=1.0, backend="exact",
                                                     safety="sampled"))
    np.testing.assert_allclose(ours.positions, theirs.positions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ours.commands[:-1], theirs.commands[:-1], rtol=0, atol=1e-12)
    assert node.ticks == scenario.steps and node.late == 0 and node.stale == 0


def test_it_waits_for_every_pose_and_stops_the_team_on_a_stale_one():
    scenario = qf.scenarios.paper_line()
    fake = FakeNode()
    node = FormationNode(fake, scenario, types=TYPES, max_age=0.2)
    q = scenario.initial_positions()
    fake.at(10.0)
    fake.deliver("/qpformation/R1/pose", pose(fake.clock.nanoseconds, 0.0, 0.0))
    assert node.tick().status == "waiting" and fake.published == {}
    send_poses(fake, scenario.robots, q, fake.at(10.05))
    first = node.tick()
    assert first.status == "ok" and np.abs(first.commands).max() > 0
    fake.at(10.30)                                         # 0.25 s after the last poses
    stale = node.tick()
    assert stale.status == "stale" and node.stale == 1
    np.testing.assert_array_equal(commands(fake, scenario.robots), np.zeros((3, 2)))
    assert "pose of R1 is 0.250 s old (max_age 0.2 s): every robot stopped" in fake.warnings[0]


def test_a_period_longer_than_its_tolerance_is_counted_late():
    scenario = qf.scenarios.paper_line()
    fake = FakeNode()
    node = FormationNode(fake, scenario, types=TYPES, late_tolerance=0.5)
    q = scenario.initial_positions()
    for t, late in ((0.0, False), (0.05, False), (0.124, False), (0.2, True), (0.25, False)):
        send_poses(fake, scenario.robots, q, fake.at(t))
        assert node.tick().late is late, t
    assert node.late == 1 and node.ticks == 5


def test_nominal_commands_are_filtered_in_place_of_the_law():
    scenario = qf.scenarios.paper_line()
    fake = FakeNode()
    node = FormationNode(fake, scenario, types=TYPES)
    q = scenario.initial_positions()
    ns = fake.at(1.0)
    send_poses(fake, scenario.robots, q, ns)
    push = {"R1": (0.0, 0.2), "R2": (0.0, -0.2), "R3": (0.0, -0.2)}   # pull R1 and R2 apart
    for r, u in push.items():
        fake.deliver(f"/qpformation/{r}/nominal", twist_of(TYPES, u))
    out = node.tick()
    want = qf.QPSafetyFilter(gain=1.0, backend="exact", safety="sampled")
    want.reset(scenario.network, scenario.dt)
    ref = want.compute(scenario.network, qf.controllers.perfect_views(scenario.network, q),
                       nominal=np.array(list(push.values())))
    np.testing.assert_allclose(out.commands, ref.u, atol=1e-12)
    np.testing.assert_allclose(commands(fake, scenario.robots), ref.u, atol=1e-12)


def test_body_frame_commands_are_the_models_forward_speed_and_turn_rate():
    scenario = qf.scenarios.paper_line(robot="unicycle")
    fake = FakeNode()
    node = FormationNode(fake, scenario, qf.ClosedFormSwitching(), types=TYPES, frame="body")
    q, theta = scenario.initial_positions(), np.array([0.0, math.pi / 2, math.pi])
    send_poses(fake, scenario.robots, q, fake.at(0.0), theta)
    out = node.tick()
    fwd, turn, _, _ = scenario.robot.linearise(theta, out.commands)
    got = [(m.linear.x, m.linear.y, m.angular.z) for m in
           (fake.published[f"/qpformation/{r}/cmd_vel"][-1] for r in scenario.robots)]
    np.testing.assert_allclose(got, np.column_stack([fwd, np.zeros(3), turn]), atol=1e-12)


@pytest.mark.parametrize("kwargs, message", [
    ({"frame": "odom"}, "frame 'odom' is not one of"),
    ({"frame": "body"}, "frame 'body' needs a robot model driven through a reference point"),
    ({"max_age": 0.0}, "max_age must be > 0"),
    ({"types": {"Twist": object}}, "types has no 'PoseStamped'"),
])
def test_bad_node_arguments_are_named_errors(kwargs, message):
    kw = {"types": TYPES, **kwargs}
    with pytest.raises(qf.QPFormationError, match=message):
        FormationNode(FakeNode(), qf.scenarios.paper_line(), **kw)


def test_the_command_without_ros_2_says_how_to_get_rclpy(capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "rclpy", None)          # as on a machine without ROS 2
    assert ros_main(["paper"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "needs ROS 2's rclpy" in err and "setup.bash" in err
