"""A stepped run streamed as it runs: the export's messages, to a list and to Foxglove."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore
from websockets.sync.client import connect

import qpformation as qf
from qpformation.envs import parallel_env
from qpformation.errors import InvalidTypeError
from qpformation.ros import result_messages
from qpformation.ros.live import foxglove_server, stream

STORE = get_typestore(Stores.ROS2_JAZZY)
PER_SAMPLE = ("/pose", "/cmd_vel", "/velocity", "/constraints", "/modes", "/markers")


class ListSink:
    def __init__(self):
        self.messages = []

    def write(self, messages):
        self.messages.extend(messages)


def _per_sample(messages):
    return [(t, ty, ns, m) for t, ty, ns, m in messages if t.endswith(PER_SAMPLE)]


def _same(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, np.ndarray):
        return np.array_equal(a, b)
    return a == b


def test_a_streamed_run_sends_the_messages_its_export_holds():
    scenario = qf.scenarios.paper_line(duration=3.0)
    sink = ListSink()
    env = stream(qf.FormationEnv(scenario, qf.ClosedFormSwitching()), sink)
    env.reset()
    assert [m[0] for m in sink.messages] == ["/qpformation/world", "/qpformation/metadata"]
    while not env.done:
        env.step()
    live, exported = _per_sample(sink.messages), _per_sample(result_messages(env.result()))
    assert len(live) == len(exported) == (3 * 3 + 3) * (scenario.steps + 1)
    for a, b in zip(live, exported):
        assert a[:3] == b[:3] and _same(a[3], b[3]), a[:3]


def test_the_pettingzoo_env_streams_through_its_own_steps():
    sink = ListSink()
    env = stream(parallel_env(qf.scenarios.paper_line(duration=1.0), shield="sampled"), sink)
    env.reset(seed=0)
    env.step({a: np.zeros(2) for a in env.agents})
    poses = [m for m in sink.messages if m[0] == "/qpformation/R1/pose"]
    assert len(poses) == 1 and poses[0][2] == 0


def test_stream_refuses_what_it_cannot_watch():
    with pytest.raises(InvalidTypeError, match="stream takes a FormationEnv"):
        stream(object(), ListSink())
    with pytest.raises(InvalidTypeError, match="the sink must have write"):
        stream(qf.FormationEnv(qf.scenarios.paper_line()), object())


def test_foxglove_clients_receive_the_robots_poses_on_loopback():
    sink = foxglove_server(host="127.0.0.1", port=0)
    scenario = qf.scenarios.paper_line(duration=5.0)
    env = stream(qf.FormationEnv(scenario, qf.ClosedFormSwitching()), sink)
    got = None
    try:
        with connect(f"ws://127.0.0.1:{sink.port}", subprotocols=["foxglove.sdk.v1"],
                     open_timeout=10) as ws:
            assert json.loads(ws.recv(timeout=10))["op"] == "serverInfo"
            env.reset()
            channels: dict[str, dict] = {}
            positions = {}
            while not env.done and got is None:
                k = env.k
                positions[int(round(env.t * 1e9))] = env.positions
                env.step()
                try:
                    frame = ws.recv(timeout=0.2)
                except TimeoutError:
                    continue
                while frame is not None:
                    if isinstance(frame, str):
                        doc = json.loads(frame)
                        for c in doc.get("channels", []):
                            channels[c["topic"]] = c
                            if c["topic"] == "/qpformation/R2/pose":
                                ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                    {"id": 7, "channelId": c["id"]}]}))
                    elif frame[0] == 1:
                        sub, stamp = struct.unpack_from("<IQ", frame, 1)
                        got = (sub, stamp, bytes(frame[13:]))
                        break
                    try:
                        frame = ws.recv(timeout=0.05)
                    except TimeoutError:
                        frame = None
            assert k < scenario.steps, "no message reached the client during the run"
    finally:
        sink.close()
    pose = channels["/qpformation/R2/pose"]
    assert pose["encoding"] == "cdr" and pose["schemaName"] == "geometry_msgs/msg/PoseStamped"
    assert pose["schemaEncoding"] == "ros2msg" and "geometry_msgs/Pose pose" in pose["schema"]
    sub, stamp, payload = got
    msg = STORE.deserialize_cdr(payload, "geometry_msgs/msg/PoseStamped")
    assert sub == 7 and msg.header.frame_id == "map"
    assert stamp == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    np.testing.assert_allclose([msg.pose.position.x, msg.pose.position.y],
                               positions[stamp][1], rtol=0, atol=1e-12)
    assert sink.sent["/qpformation/R2/pose"] >= 1
