"""The benchmark table's shape (no timing is asserted: speed lives in the benchmarks)."""

from __future__ import annotations

import math

from support.qp_problems import installed

from qpformation.bench.qp import bench_rows


def test_bench_rows_table():
    backends = [b for b in ("qpsolvers",) if installed(b)]
    rows = bench_rows(sizes=(10, 60), repeats=1, loop_sizes=(60,), min_time=1e-4,
                      backends=backends, jitter=0.4)
    keys = set(rows[0])
    assert all(set(r) == keys for r in rows)
    assert {"size", "row", "team_step_ms", "per_robot_us", "ratio", "target"} <= keys
    names = [r["row"] for r in rows]
    assert names.count("closed-form team step") == 2 and names.count("qp-exact team step") == 2
    exact60 = next(r for r in rows if r["row"] == "qp-exact team step" and r["size"] == 60)
    assert exact60["qp_robots"] > 0 and exact60["ratio"] > 0
    assert "raw exact pure-Python single solve" in names
    if backends:
        wrapped = next(r for r in rows if r["row"] == "raw qpsolvers + daqp")
        assert wrapped["ratio"] > 0 and not math.isnan(wrapped["raw_us"])
    for r in rows:
        assert all(isinstance(v, (str, float)) for v in r.values())
