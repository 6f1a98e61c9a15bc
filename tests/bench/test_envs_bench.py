"""The vector environment's benchmark table: its shape, and the two ways agree (no timing)."""

from __future__ import annotations

import pytest

pytest.importorskip("gymnasium", reason="the 'envs' extra is not installed")

from qpformation.bench import envs_  # noqa: E402
from qpformation.bench.envs_ import bench_actions, env_rows  # noqa: E402
from qpformation.cli import main  # noqa: E402


def test_env_rows_table():
    rows = env_rows(sizes=(1, 3), shields=("sampled", None), repeats=1, min_time=1e-3,
                    check_steps=2)
    assert [(r["M"], r["shield"]) for r in rows] == [("1", "sampled"), ("1", "none"),
                                                    ("3", "sampled"), ("3", "none")]
    keys = set(rows[0])
    assert all(set(r) == keys for r in rows)
    for r in rows:
        assert r["separate [steps/s]"] > 0 and r["vector [steps/s]"] > 0
        assert r["ratio"] == pytest.approx(r["vector [steps/s]"] / r["separate [steps/s]"])
        assert r["equal"] == "bit for bit"
    assert bench_actions(4).shape == (4, 3, 2)


def test_bench_envs_runs_the_env_rows(monkeypatch):
    calls = []
    monkeypatch.setattr(envs_, "main", lambda: calls.append("envs"))
    assert main(["bench", "--envs"]) == 0
    assert calls == ["envs"]
