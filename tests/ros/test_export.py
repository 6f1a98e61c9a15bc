"""A run exported as MCAP and rosbag2 reads back exactly; each library opens the other's file."""

from __future__ import annotations

import json

import mcap.reader as mcap_reader
import numpy as np
import pytest
import rosbags.highlevel as rosbags_highlevel
from mcap_ros2.decoder import DecoderFactory

import qpformation as qf
from qpformation.errors import ExportError, QPFormationError
from qpformation.ros import TOPICS, export, read_run


def decoded(path, topics):
    """``(channel, message, decoded message)`` of ``topics``: mcap's reader, mcap-ros2's decoder."""
    with open(path, "rb") as fh:
        reader = mcap_reader.make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, message, ros in reader.iter_decoded_messages(topics=topics):
            yield channel, message, ros


def _topics(robots):
    out = set()
    for t in TOPICS:
        out |= {t.name.format(robot=r) for r in robots} if "{robot}" in t.name else {t.name}
    return out


@pytest.fixture(scope="module")
def exported(paper_run, tmp_path_factory):
    d = tmp_path_factory.mktemp("export")
    return {"mcap": paper_run.to_mcap(d / "run.mcap"),
            "bag": paper_run.to_rosbag2(d / "run_bag"),
            "sqlite": paper_run.to_rosbag2(d / "run_db", storage="sqlite3")}


def test_an_mcap_validates_with_the_mcap_library_and_counts_its_messages(paper_run, exported):
    T, n = len(paper_run.t), len(paper_run.robots)
    with open(exported["mcap"], "rb") as fh:
        reader = mcap_reader.make_reader(fh, validate_crcs=True)
        summary = reader.get_summary()
        header = reader.get_header()
        stamps: dict[str, list[int]] = {}
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            assert message.log_time == message.publish_time
            stamps.setdefault(channel.topic, []).append(message.log_time)
        meta = [m.metadata for m in reader.iter_metadata()]
    assert header.profile == "ros2"
    assert set(stamps) == _topics(paper_run.robots)
    per_sample = [t for t in stamps if t not in ("/qpformation/world", "/qpformation/metadata")]
    assert {len(stamps[t]) for t in per_sample} == {T}
    assert len(stamps["/qpformation/metadata"]) == 1
    assert summary.statistics.message_count == (3 * n + 3) * T + 2
    expected = [int(round(t * 1e9)) for t in paper_run.t]
    assert stamps["/qpformation/R2/pose"] == expected
    assert meta and json.loads(meta[0]["robots"]) == list(paper_run.robots)


def test_mcap_ros2_decodes_the_poses_of_the_run(paper_run, exported):
    got: dict[str, list[tuple[float, float]]] = {}
    for channel, _, msg in decoded(exported["mcap"], ["/qpformation/R3/pose"]):
        p = msg.pose.position
        assert msg.header.frame_id == "map"
        got.setdefault(channel.topic, []).append((p.x, p.y))
    np.testing.assert_allclose(got["/qpformation/R3/pose"], paper_run.positions[:, 2],
                               rtol=0, atol=1e-9)


def test_a_bag_written_by_rosbags_opens_with_the_mcap_reader(paper_run, exported):
    files = list(exported["bag"].glob("*.mcap"))
    assert (exported["bag"] / "metadata.yaml").is_file() and len(files) == 1
    xs = [msg.pose.position.y for _, _, msg in decoded(files[0], ["/qpformation/R1/pose"])]
    np.testing.assert_allclose(xs, paper_run.positions[:, 0, 1], rtol=0, atol=1e-9)


def test_an_mcap_written_by_the_mcap_library_opens_with_rosbags(paper_run, exported):
    with rosbags_highlevel.AnyReader([exported["mcap"]]) as reader:
        conns = [c for c in reader.connections if c.topic == "/qpformation/R2/cmd_vel"]
        assert conns[0].msgtype == "geometry_msgs/msg/TwistStamped"
        u = [(msg.twist.linear.x, msg.twist.linear.y)
             for c, _, raw in reader.messages(connections=conns)
             for msg in [reader.deserialize(raw, c.msgtype)]]
    np.testing.assert_allclose(u, paper_run.commands[:, 1], rtol=0, atol=1e-9)


@pytest.mark.parametrize("kind", ["mcap", "bag", "sqlite"])
def test_export_and_read_back_gives_the_run(paper_run, exported, kind):
    back = read_run(exported[kind])
    assert back.robots == paper_run.robots
    np.testing.assert_allclose(back.positions, paper_run.positions, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.t, paper_run.t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.commands, paper_run.commands, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.velocities, paper_run.velocities, rtol=0, atol=1e-9)
    np.testing.assert_allclose(back.constraint_values, paper_run.constraint_values, atol=1e-12)
    assert np.array_equal(back.modes, paper_run.modes)
    assert back.faults == paper_run.faults and back.dt == paper_run.dt


def test_the_markers_colour_edges_by_state_and_label_g(paper_run, exported):
    k = int(np.argmax(paper_run.constraint_values[:, 1]))       # the closest call of R3->R2
    stamp = int(round(paper_run.t[k] * 1e9))
    for _, message, msg in decoded(exported["mcap"], ["/qpformation/markers"]):
        if message.log_time == stamp:
            markers = {(x.ns, x.id): x for x in msg.markers}
            break
    g = paper_run.constraint_values[k, 1]
    assert markers[("g", 1)].text == f"R3->R2: g = {g:.3f}"
    assert len(markers[("constraints", 0)].points) == 2 * len(paper_run.constraint_labels)
    state = 2 if g >= 0 else 1 if g >= paper_run.delta[1] else 0
    colour = markers[("constraints", 0)].colors[2]
    want = {0: (0.17, 0.63), 1: (1.0, 0.5), 2: (0.84, 0.15)}[state]
    assert (round(colour.r, 2), round(colour.g, 2)) == want


def test_a_start_stamp_shifts_every_message(paper_run, tmp_path):
    p = paper_run.to_mcap(tmp_path / "late.mcap", start=1.7e9)
    with open(p, "rb") as fh:
        first = next(mcap_reader.make_reader(fh).iter_messages())[2]
    assert first.log_time == int(1.7e18)
    back = read_run(p)
    assert back.meta["recorded"]["start"] == pytest.approx(1.7e9)
    np.testing.assert_allclose(back.t, paper_run.t, atol=1e-6)


def test_an_existing_path_is_refused_without_force_and_replaced_with_it(paper_run, tmp_path):
    p = paper_run.to_mcap(tmp_path / "run.mcap")
    size = p.stat().st_size
    with pytest.raises(ExportError, match="exists; not replacing it without force"):
        paper_run.to_mcap(p)
    short = qf.simulate(qf.scenarios.paper_line(duration=5.0), qf.ClosedFormSwitching())
    assert short.to_mcap(p, force=True) == p and p.stat().st_size < size
    bag = paper_run.to_rosbag2(tmp_path / "bag")
    with pytest.raises(ExportError, match="exists"):
        export(paper_run, bag)
    export(short, bag, force=True)
    assert len(read_run(bag).t) == len(short.t)
    assert [q.name for q in tmp_path.iterdir() if q.name.startswith(".")] == []


def test_force_never_replaces_a_folder_that_is_not_a_bag(paper_run, tmp_path):
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("keep")
    with pytest.raises(ExportError, match="not a bag; not replacing it even with force"):
        paper_run.to_rosbag2(tmp_path / "mine", force=True)
    assert (tmp_path / "mine" / "notes.txt").read_text() == "keep"


@pytest.mark.parametrize("call, message", [
    (lambda r, d: r.to_mcap(d / "run.bag"), "ends in .mcap"),
    (lambda r, d: r.to_mcap(d / "nope" / "run.mcap"), "does not exist"),
    (lambda r, d: r.to_mcap(d), "is a folder"),
    (lambda r, d: r.to_rosbag2(d / "run.mcap"), "is a folder; for one MCAP file"),
    (lambda r, d: r.to_rosbag2(d / "b", storage="leveldb"), "storage 'leveldb'"),
    (lambda r, d: r.to_mcap(d / "r.mcap", distro="rolling"), "distribution 'rolling'"),
    (lambda r, d: r.to_mcap(d / "r.mcap", start=float("nan")), "start must be a number"),
    (lambda r, d: r.to_mcap(d / "r.mcap", force="yes"), "force"),
    (lambda r, d: r.to_mcap(d / "r.mcap", speed=2), "takes no argument 'speed'"),
])
def test_bad_export_arguments_are_named_errors(paper_run, tmp_path, call, message):
    with pytest.raises(QPFormationError, match=message):
        call(paper_run, tmp_path)
    assert not (tmp_path / "r.mcap").exists() and not (tmp_path / "b").exists()


def test_a_robot_name_that_cannot_be_a_topic_is_refused(tmp_path):
    sc = qf.scenarios.paper_line()
    f = sc.formation
    renamed = qf.Scenario(
        qf.FormationGraph("lead one", f.goal, [("lead one", "R2", (0.0, -1.0)),
                                              ("R2", "R3", (0.0, -1.0))]),
        [qf.RangeConstraint("R2", "lead one", 1.6, 1.3), qf.RangeConstraint("R3", "R2", 1.6, 1.3)],
        {"lead one": (0.0, 0.0), "R2": (0.0, -1.0), "R3": (0.0, -2.0)}, duration=1.0)
    run = qf.simulate(renamed, qf.ClosedFormSwitching())
    with pytest.raises(QPFormationError, match="robot 'lead one' cannot name a ROS 2 topic"):
        run.to_mcap(tmp_path / "r.mcap")
    assert not (tmp_path / "r.mcap").exists()
