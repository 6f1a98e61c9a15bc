"""Recorded poses read as a run: the same metrics as the run recorded, and the bad recordings."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

import qpformation as qf
from qpformation.errors import InvalidTypeError, RecordingError
from qpformation.ros import read_run, replay_scenario

STORE = get_typestore(Stores.ROS2_HUMBLE)
T_ = STORE.types
EPOCH = 1_700_000_000.0
EPOCH_NS = 1_700_000_000 * 10**9
WALL_CLOCK = {"control_time_median", "control_time_max"}
COMMANDED = {"price_of_safety", "price_of_safety_max"}    # needs the commands, not recorded


def _header(ns, frame="odom"):
    return T_["std_msgs/msg/Header"](
        stamp=T_["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
        frame_id=frame)


def _pose(x, y):
    return T_["geometry_msgs/msg/Pose"](
        position=T_["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=0.0),
        orientation=T_["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))


def _odometry(t, x, y):
    cov = np.zeros(36)
    zero = T_["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    return T_["nav_msgs/msg/Odometry"](
        header=_header(t), child_frame_id="base_link",
        pose=T_["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(x, y), covariance=cov),
        twist=T_["geometry_msgs/msg/TwistWithCovariance"](
            twist=T_["geometry_msgs/msg/Twist"](linear=zero, angular=zero), covariance=cov))


def _pose_stamped(t, x, y):
    return T_["geometry_msgs/msg/PoseStamped"](header=_header(t), pose=_pose(x, y))


def record(path, run, topics, every=None, order=None, storage=StoragePlugin.SQLITE3):
    """A bag as a robot team's own recorder would write it: poses only, on their topics."""
    kinds = {t: ("nav_msgs/msg/Odometry" if t.endswith("odom")
                 else "geometry_msgs/msg/PoseStamped") for t in topics.values()}
    every = every or {}
    with Writer(path, version=8, storage_plugin=storage) as bag:
        conns = {t: bag.add_connection(t, kinds[t], typestore=STORE) for t in topics.values()}
        for k, t in enumerate(run.t):
            for i, r in enumerate(run.robots):
                if r not in topics or k % every.get(r, 1):
                    continue
                topic = topics[r]
                stamp = EPOCH_NS + int(round(1e9 * (order(k, t) if order is not None and r == "R2"
                                                    else t)))
                x, y = run.positions[k, i]
                msg = (_odometry if kinds[topic].endswith("Odometry") else _pose_stamped)(
                    stamp, x, y)
                bag.write(conns[topic], EPOCH_NS + int(round(t * 1e9)),
                          STORE.serialize_cdr(msg, kinds[topic]))
    return path


MAPPING = {"R1": "/tb3_0/odom", "R2": "/tb3_1/pose", "R3": "/tb3_2/pose"}


def test_recorded_poses_give_the_metrics_of_the_run_recorded(paper_run, tmp_path):
    bag = record(tmp_path / "real", paper_run, MAPPING)
    scenario = qf.scenarios.paper_line()
    back = read_run(bag, scenario, topics=MAPPING)
    assert back.meta["recorded"]["start"] == pytest.approx(EPOCH)
    assert back.meta["recorded"]["resampled"] is False and back.dt == scenario.dt
    np.testing.assert_allclose(back.positions, paper_run.positions, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.t, paper_run.t, rtol=0, atol=1e-6)
    assert np.array_equal(back.modes, paper_run.modes)
    ours, theirs = qf.metrics.summary(paper_run), qf.metrics.summary(back)
    assert set(ours) == set(theirs)
    for key in sorted(set(ours) - WALL_CLOCK - COMMANDED):
        assert theirs[key] == pytest.approx(ours[key], rel=1e-6, abs=1e-9, nan_ok=True), key
    qf.plot.coordinates(back, axis="y")                      # Fig. 7 draws recorded data


def test_robots_recorded_at_other_rates_are_resampled_on_one_clock(paper_run, tmp_path):
    bag = record(tmp_path / "rates", paper_run, MAPPING, every={"R3": 2})
    back = read_run(bag, qf.scenarios.paper_line(), topics=MAPPING)
    assert back.meta["recorded"]["resampled"] is True
    assert len(back.t) == len(paper_run.t)
    np.testing.assert_allclose(back.positions, paper_run.positions, rtol=0, atol=2e-3)
    np.testing.assert_allclose(back.positions[::2, 2], paper_run.positions[::2, 2], atol=1e-9)


def test_the_recorded_start_is_replayed_as_a_scenario(paper_run, tmp_path):
    moved = qf.simulate(qf.scenarios.paper_line().replace(
        initial={"R1": (0.3, 0.0), "R2": (0.1, -1.1), "R3": (-0.2, -2.0)}),
        qf.ClosedFormSwitching())
    bag = record(tmp_path / "start", moved, MAPPING)
    scenario = replay_scenario(bag, qf.scenarios.paper_line(), topics=MAPPING)
    assert scenario.initial == {"R1": (0.3, 0.0), "R2": (0.1, -1.1), "R3": (-0.2, -2.0)}
    again = qf.simulate(scenario, qf.ClosedFormSwitching())
    np.testing.assert_allclose(again.positions, moved.positions, atol=1e-12)
    assert replay_scenario(paper_run, scenario).initial == qf.scenarios.paper_line().initial


def test_a_bag_without_the_topics_names_the_missing_and_the_found(paper_run, tmp_path):
    bag = record(tmp_path / "two", paper_run, {"R1": "/tb3_0/odom", "R2": "/tb3_1/pose"})
    with pytest.raises(RecordingError, match=r"has no topic /tb3_2/pose; it holds "
                                             r"/tb3_0/odom, /tb3_1/pose") as err:
        read_run(bag, qf.scenarios.paper_line(), topics=MAPPING)
    assert err.value.missing == ("/tb3_2/pose",)
    assert err.value.found == ("/tb3_0/odom", "/tb3_1/pose")
    with pytest.raises(RecordingError, match=r"no topics /qpformation/R1/pose, "
                                             r"/qpformation/R2/pose, /qpformation/R3/pose"):
        read_run(bag, qf.scenarios.paper_line())


def test_timestamps_out_of_order_are_refused_naming_the_topic(paper_run, tmp_path):
    def swap(k, t):                         # R2's 11th and 12th poses swap their stamps
        return paper_run.t[11] if k == 10 else paper_run.t[10] if k == 11 else t
    bag = record(tmp_path / "order", paper_run, MAPPING, order=swap)
    with pytest.raises(RecordingError, match=r"topic /tb3_1/pose: timestamps out of order: "
                                             r"message 11 is stamped 1700000000.500000000 s, "
                                             r"not after message 10's 1700000000.550000000 s"):
        read_run(bag, qf.scenarios.paper_line(), topics=MAPPING)


def test_the_mapping_must_name_every_robot_and_no_other(paper_run, tmp_path):
    bag = record(tmp_path / "map", paper_run, MAPPING)
    short = {"R1": "/tb3_0/odom", "R2": "/tb3_1/pose"}
    with pytest.raises(RecordingError, match="robots 'R3' of the scenario is|robot 'R3' of the "
                                             "scenario is missing from the mapping") as err:
        read_run(bag, qf.scenarios.paper_line(), topics=short)
    assert err.value.missing == ("R3",)
    with pytest.raises(RecordingError, match="names robot 'R9', which is not one of the robots"):
        read_run(bag, qf.scenarios.paper_line(), topics={**MAPPING, "R9": "/tb3_9/pose"})
    exported = paper_run.to_mcap(tmp_path / "run.mcap")
    with pytest.raises(RecordingError, match="robot 'R2' of the recording is missing from the "
                                             "mapping"):
        read_run(exported, topics={"R1": "/qpformation/R1/pose", "R3": "/qpformation/R3/pose"})


def test_recordings_read_runs_cannot_use_are_named_errors(paper_run, tmp_path):
    bag = record(tmp_path / "real", paper_run, MAPPING)
    with pytest.raises(RecordingError, match="not this library's export .* give the scenario"):
        read_run(bag, topics=MAPPING)
    with pytest.raises(RecordingError, match="holds no /qpformation/<robot>/pose topic"):
        read_run(bag)
    with pytest.raises(RecordingError, match="no such file or folder"):
        read_run(tmp_path / "nothing.mcap")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(RecordingError, match="not a recording"):
        read_run(tmp_path / "notes.txt")
    (tmp_path / "fake.mcap").write_bytes(b"\x89MCAP0\r\n garbage")
    with pytest.raises(RecordingError, match="cannot be read as a ROS 2 recording"):
        read_run(tmp_path / "fake.mcap")
    exported = paper_run.to_mcap(tmp_path / "run.mcap")
    with pytest.raises(RecordingError, match=r"/qpformation/R1/cmd_vel \(robot 'R1'\) holds "
                                             "geometry_msgs/msg/TwistStamped, not a pose"):
        read_run(exported, topics={r: f"/qpformation/{r}/cmd_vel" for r in paper_run.robots})
    with pytest.raises(InvalidTypeError, match="scenario must be a Scenario"):
        read_run(exported, "paper")
    with pytest.raises(qf.QPFormationError, match="dt must be > 0|dt"):
        read_run(exported, dt=-1.0)
