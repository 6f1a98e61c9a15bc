"""The simulator: sample-and-hold, saturation, faults, determinism, SimResult I/O."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd
import pytest

import qpformation as qf
from qpformation.model.robots import saturate

DT = 0.125   # exact in binary: sample times and fault windows compare exactly


@dataclass
class Scripted:
    """A controller that commands a fixed velocity per robot and records its calls."""

    u: np.ndarray
    name: str = "scripted"
    calls: list[float] = field(default_factory=list)
    seen: list[np.ndarray] = field(default_factory=list)

    def reset(self, network: qf.model.Network, dt: float) -> None:
        self.calls.clear()
        self.seen.clear()

    def compute(self, network: qf.model.Network, views: qf.controllers.Views,
                nominal: Any = None) -> qf.controllers.ControlOutput:
        self.calls.append(views.t)
        self.seen.append(views.own.copy())
        n, m = network.n, network.m
        k = len(self.calls)
        info = {"step": np.full(n, k, dtype=np.int64), "flag": np.arange(n) % 2 == 0,
                "score": np.linspace(0.0, 1.0, n) * k}
        return qf.controllers.ControlOutput(self.u.copy(), np.zeros(n, dtype=np.int8),
                                            np.full(n, np.nan),
                                np.zeros(m), np.zeros(m, dtype=bool), info)


def line(faults: tuple[qf.Fault, ...] = (), duration: float = 3.0, max_speed: float = 0.2
         ) -> qf.Scenario:
    return qf.scenarios.paper_line(faults=faults, duration=duration, dt=DT, max_speed=max_speed)


def test_sample_and_hold() -> None:
    u = np.array([[0.0, 0.1], [0.05, 0.0], [-0.1, 0.1]])
    ctrl = Scripted(u)
    sc = line()
    r = qf.simulate(sc, ctrl)
    T = sc.steps + 1
    assert T == 25 and r.t.shape == (T,)
    # one control computation per sample, at t_k = k·dt, seeing the sampled positions
    assert ctrl.calls == [k * DT for k in range(T)]
    np.testing.assert_array_equal(np.array(ctrl.seen), r.positions)
    # the command is held over the period: q_{k+1} = q_k + dt·u_k
    np.testing.assert_allclose(np.diff(r.positions, axis=0), DT * np.broadcast_to(u, (T - 1, 3, 2)),
                               atol=1e-15)
    np.testing.assert_array_equal(r.velocities[:-1], np.broadcast_to(u, (T - 1, 3, 2)))
    np.testing.assert_array_equal(r.velocities[-1], 0.0)
    np.testing.assert_array_equal(r.commands, np.broadcast_to(u, (T, 3, 2)))


def test_speed_saturated_by_norm_keeping_direction() -> None:
    u = np.array([[3.0, 4.0], [0.1, -0.1], [0.0, -0.3]])   # |u| = 5, 0.141, 0.3
    r = qf.simulate(line(max_speed=0.2), Scripted(u))
    v = r.velocities[0]
    np.testing.assert_allclose(v[0], [0.12, 0.16], atol=1e-15)    # 0.2 · (3, 4)/5
    np.testing.assert_array_equal(v[1], u[1])                      # under the limit: as is
    np.testing.assert_allclose(v[2], [0.0, -0.2], atol=1e-15)
    np.testing.assert_array_equal(r.limited[0], [True, False, True])
    np.testing.assert_array_equal(r.commands[0], u)                # the command is recorded raw
    sat, lim = saturate(u, 0.2)
    np.testing.assert_allclose(np.linalg.norm(sat, axis=1), [0.2, np.hypot(0.1, 0.1), 0.2])
    np.testing.assert_array_equal(lim, [True, False, True])


def test_stop_fault_holds_the_robot_still() -> None:
    u = np.array([[0.0, 0.1], [0.0, 0.1], [0.0, 0.1]])
    r = qf.simulate(line(faults=(qf.Stop("R2", start=1.0, duration=0.5),)), Scripted(u))
    i = r.robots.index("R2")
    active = (r.t >= 1.0) & (r.t < 1.5)
    assert active.sum() == 4
    np.testing.assert_array_equal(r.velocities[active, i], 0.0)
    np.testing.assert_array_equal(r.speed_factor[active, i], 0.0)
    np.testing.assert_array_equal(r.speed_factor[~active, i], 1.0)
    k0, k1 = np.flatnonzero(active)[[0, -1]]
    np.testing.assert_array_equal(r.positions[k0:k1 + 2, i], np.broadcast_to(r.positions[k0, i],
                                                                             (k1 - k0 + 2, 2)))
    # moves before and after; the others are unaffected
    assert r.positions[k0, i, 1] > r.positions[0, i, 1]
    assert r.positions[-1, i, 1] > r.positions[k1 + 1, i, 1]
    np.testing.assert_array_equal(r.speed_factor[:, [0, 2]], 1.0)
    assert r.faults == [{"type": "Stop", "robot": "R2", "start": 1.0, "duration": 0.5}]


def test_stop_for_good() -> None:
    u = np.full((3, 2), 0.1)
    r = qf.simulate(line(faults=(qf.Stop("R3", start=0.5),)), Scripted(u))
    i = r.robots.index("R3")
    k = int(0.5 / DT)
    np.testing.assert_array_equal(r.positions[k:, i], np.broadcast_to(r.positions[k, i],
                                                                      (len(r.t) - k, 2)))
    assert r.faults[0]["duration"] is None


def test_slow_fault_scales_speed() -> None:
    u = np.array([[0.0, 1.0], [0.0, 0.1], [0.0, 0.1]])
    r = qf.simulate(line(faults=(qf.Slow("R1", factor=0.25, start=0.0, duration=1.0),)),
                    Scripted(u))
    active = r.t < 1.0
    # saturated first (0.2 m/s), then scaled: 0.05 m/s, direction kept
    np.testing.assert_allclose(r.velocities[active, 0], np.broadcast_to([0.0, 0.05],
                                                                        (active.sum(), 2)))
    after = r.velocities[~active, 0][:-1]
    np.testing.assert_allclose(after, np.broadcast_to([0.0, 0.2], after.shape))
    np.testing.assert_array_equal(r.speed_factor[active, 0], 0.25)


def test_overlapping_faults_multiply() -> None:
    u = np.full((3, 2), 0.1)
    faults = (qf.Slow("R1", factor=0.5, start=0.0, duration=1.0),
              qf.Slow("R1", factor=0.5, start=0.5, duration=1.0))
    r = qf.simulate(line(faults=faults), Scripted(u))
    np.testing.assert_array_equal(r.speed_factor[(r.t >= 0.5) & (r.t < 1.0), 0], 0.25)


def test_closed_form_run_with_slow_fault_obeys_the_law(law_checker) -> None:
    sc = qf.scenarios.paper_line(faults=[qf.Slow("R3", factor=0.3, start=5.0, duration=8.0)],
                                 duration=25.0)
    r = qf.simulate(sc, qf.ClosedFormSwitching(gain=1.0))
    law_checker(r, gain=1.0)
    i = r.robots.index("R3")
    active = (r.t >= 5.0) & (r.t < 13.0)
    sat, _ = saturate(r.commands[active, i], 0.2)
    np.testing.assert_allclose(r.velocities[active, i], 0.3 * sat, atol=1e-15)


def _arrays_equal(a: qf.SimResult, b: qf.SimResult, skip: tuple[str, ...] = ()) -> None:
    for name in qf.SimResult._ARRAYS:
        if name in skip:
            continue
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        assert np.array_equal(x, y, equal_nan=True), name
    assert a.info.keys() == b.info.keys()
    for key in a.info:
        assert a.info[key].dtype == b.info[key].dtype, key
        assert np.array_equal(a.info[key], b.info[key], equal_nan=True), key


def test_deterministic(law_checker) -> None:
    sc = qf.scenarios.paper_fig1(faults=[qf.Stop("R4", start=2.0, duration=3.0)], duration=10.0)
    a = qf.simulate(sc, qf.ClosedFormSwitching(gain=1.0))
    b = qf.simulate(sc, qf.ClosedFormSwitching(gain=1.0))
    _arrays_equal(a, b, skip=("control_time",))      # wall time is the only thing that varies
    law_checker(a, gain=1.0)
    assert a.robots == b.robots and a.faults == b.faults
    wall = ("timing",)                                 # wall-clock facts, if recorded
    assert {k: v for k, v in a.meta.items() if k not in wall} == {
        k: v for k, v in b.meta.items() if k not in wall}


@pytest.mark.parametrize("which", ["closed-form", "scripted"])
def test_save_load_round_trip(tmp_path, which: str, law_checker) -> None:
    sc = line(faults=(qf.Stop("R3", start=1.0), qf.Slow("R2", factor=0.5, start=0.5,
                                                         duration=1.0)))
    ctrl = qf.ClosedFormSwitching(gain=1.0) if which == "closed-form" else Scripted(
        np.full((3, 2), 0.1))
    r = qf.simulate(sc, ctrl)
    if which == "closed-form":
        law_checker(r, gain=1.0)
    path = r.save(tmp_path / "run.npz")
    back = qf.SimResult.load(path)
    _arrays_equal(r, back)
    assert back.robots == r.robots and back.constraint_labels == r.constraint_labels
    assert back.meta == r.meta and back.faults == r.faults
    if which == "scripted":
        assert back.info["step"].dtype == np.int64 and back.info["flag"].dtype == np.bool_
    assert back.dt == r.dt and back.controller == r.controller
    np.testing.assert_array_equal(back.setpoints(), r.setpoints())


def test_load_rejects_a_foreign_file(tmp_path) -> None:
    p = tmp_path / "other.npz"
    np.savez(p, x=np.zeros(3))
    with pytest.raises(qf.QPFormationError, match="other.npz"):
        qf.SimResult.load(p)
    q = tmp_path / "junk.npz"
    q.write_text("not a zip")
    with pytest.raises(qf.QPFormationError, match="junk.npz"):
        qf.SimResult.load(q)


def test_to_frame_shape_and_columns() -> None:
    r = qf.simulate(line(), Scripted(np.full((3, 2), 0.1)))
    df = r.to_frame()
    T, n = r.modes.shape
    assert df.shape[0] == T * n
    base = ["t", "robot", "x", "y", "ux", "uy", "vx", "vy", "mode", "alpha", "speed_factor"]
    assert list(df.columns) == base + ["step", "flag", "score"]
    row = df.iloc[7 * n + 2]                     # sample 7, robot R3
    assert row["t"] == r.t[7] and row["robot"] == "R3"
    assert row["x"] == r.positions[7, 2, 0] and row["y"] == r.positions[7, 2, 1]
    assert row["vy"] == r.velocities[7, 2, 1] and row["step"] == 8
    assert isinstance(df["mode"].dtype, pd.CategoricalDtype)
    assert list(df["mode"].cat.categories) == ["SAFE", "CRITICAL", "UNSAFE"]


def test_to_frame_modes_of_closed_form_run(paper_run: qf.SimResult) -> None:
    df = paper_run.to_frame()
    assert df.shape == (paper_run.t.size * 3, 11)
    counts = df.groupby("robot", observed=True)["mode"].value_counts()
    for i, r in enumerate(paper_run.robots):
        for m in qf.Mode:
            assert counts[(r, m.name)] == np.sum(paper_run.modes[:, i] == m)
    cf = paper_run.constraints_frame()
    assert cf.shape == (paper_run.t.size * 2, 5)
    np.testing.assert_allclose(cf["distance"].to_numpy(), paper_run.edge_distances().ravel())


def test_result_metadata(paper_run: qf.SimResult) -> None:
    r = paper_run
    assert r.robots == ("R1", "R2", "R3") and r.constraint_labels == ("R2->R1", "R3->R2")
    assert r.dt == 0.05 and r.controller == "closed-form"
    assert r.positions.shape == (901, 3, 2) and r.constraint_values.shape == (901, 2)
    assert r.modes.dtype == np.int8
    np.testing.assert_array_equal(r.t, np.arange(901) * 0.05)
    # the recorded g are the true constraint values of the recorded positions
    d2 = np.sum((r.positions[:, r.source] - r.positions[:, r.target])**2, axis=-1)
    np.testing.assert_allclose(r.constraint_values, d2 - 1.6**2, atol=1e-12)
    assert math.isclose(r.meta["duration"], 45.0)
