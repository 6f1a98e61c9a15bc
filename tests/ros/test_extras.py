"""Without its extra, each ROS 2 feature says which extra to install; the rest runs without."""

from __future__ import annotations

import subprocess
import sys

import pytest

import qpformation as qf
from qpformation.errors import MissingExtraError

WRAPPERS = ("qpformation.ros.cdr_", "qpformation.ros.mcap_", "qpformation.ros.rosbag2_",
            "qpformation.ros.foxglove_", "qpformation.ros.zenoh_")


def _without(monkeypatch, *packages):
    for p in packages:
        monkeypatch.setitem(sys.modules, p, None)
    for m in WRAPPERS:
        monkeypatch.delitem(sys.modules, m, raising=False)


@pytest.mark.parametrize("packages, call, extra", [
    (("mcap", "mcap.writer"), lambda r, d: r.to_mcap(d / "r.mcap"), "qpformation[ros]"),
    (("rosbags", "rosbags.typesys", "rosbags.highlevel", "rosbags.rosbag2",
      "rosbags.interfaces", "rosbags.rosbag2.metadata"),
     lambda r, d: r.to_rosbag2(d / "b"), "qpformation[ros]"),
    (("foxglove",), lambda r, d: __import__("qpformation.ros.live", fromlist=["x"])
     .foxglove_server(port=0), "qpformation[live]"),
    (("zenoh",), lambda r, d: __import__("qpformation.ros.zenoh_"), "qpformation[zenoh]"),
])
def test_a_missing_extra_names_its_install_command(monkeypatch, tmp_path, paper_run,
                                                   packages, call, extra):
    _without(monkeypatch, *packages)
    with pytest.raises(MissingExtraError, match=extra.replace("[", r"\[").replace("]", r"\]")):
        call(paper_run, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_stepping_and_importing_the_package_need_none_of_the_extras():
    code = ("import sys\n"
            "for m in ('rosbags', 'mcap', 'mcap_ros2', 'foxglove', 'zenoh'):\n"
            "    sys.modules[m] = None\n"
            "import qpformation as qf, qpformation.ros, qpformation.ros.live as live\n"
            "class S:\n    n = 0\n    def write(self, ms): S.n += len(list(ms))\n"
            "env = live.stream(qf.FormationEnv(qf.scenarios.paper_line(duration=0.5),"
            " qf.ClosedFormSwitching()), S())\n"
            "env.reset()\nwhile not env.done: env.step()\nprint(S.n)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert int(out) == 2 + 12 * 11
    assert qf.simulate(qf.scenarios.paper_line(duration=0.5), qf.ClosedFormSwitching())
