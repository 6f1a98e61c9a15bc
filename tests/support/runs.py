"""Shared test runs: random faulted trees, noisy sensing, the controllers of the batch tests.

:func:`tree` draws a random tree with stops, slowdowns and failures; :func:`noisy` a
sensing of every kind; :data:`CONTROLLERS` the controllers that every batched and
stepped run is checked with; :func:`assert_same` says two results are equal bit for
bit, apart from wall-clock quantities.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

import qpformation as qf

ARRAYS = ("t", "positions", "commands", "velocities", "modes", "alpha", "constraint_values",
          "delta", "speed_factor", "states", "inputs", "limited")
WALL_CLOCK = {"solve_time"}
QP = qf.qp.QPStatus


def tree(k: int, n: int, duration: float, sensing=None, robot=None, jitter: float = 0.4,
          **kw) -> qf.Scenario:
    rng = np.random.default_rng(1000 + k)
    faults = [qf.Stop(f"R{int(rng.integers(1, n))}", float(rng.uniform(0, duration / 2)),
                      float(rng.uniform(0.1, max(duration / 2, 0.2))))]
    if k % 3 == 0:
        faults.append(qf.Slow(f"R{int(rng.integers(0, n))}", 0.0, duration / 3, factor=0.4))
    if k % 4 == 1:
        faults.append(qf.Fail(f"R{int(rng.integers(1, n))}", float(rng.uniform(0, duration))))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.QPFormationWarning)
        return qf.scenarios.random_tree(n, seed=k, jitter=jitter, duration=duration,
                                        faults=faults, sensing=sensing, robot=robot,
                                        both_directions=k % 2 == 1, **kw)


def replaced(sc: qf.Scenario, **changes) -> qf.Scenario:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.QPFormationWarning)
        return sc.replace(**changes)


def noisy(k: int) -> qf.Sensing:
    return qf.Sensing(noise_std=0.01 * (1 + k % 3), latency=0.03 * (k % 4),
                      loss_probability=0.05 * (k % 3), velocity_smoothing=0.1 * (k % 2))


def sweep(count: int = 10, with_noise: bool = True) -> list[qf.Scenario]:
    """``count`` trees of various sizes and durations, every other one with :func:`noisy`."""
    sizes = [2, 9, 4, 15, 7, 3, 12, 5, 20, 6, 8, 11]
    durations = [2.0, 3.5, 1.0, 3.0, 2.5]
    return [tree(k, sizes[k % len(sizes)], durations[k % len(durations)],
                 sensing=noisy(k) if with_noise and k % 2 == 0 else None)
            for k in range(count)]


def assert_same(batched: qf.SimResult, lone: qf.SimResult) -> None:
    """Bit for bit equal, apart from wall-clock quantities."""
    assert batched.robots == lone.robots
    assert batched.constraint_labels == lone.constraint_labels
    for name in ARRAYS:
        a, b = getattr(batched, name), getattr(lone, name)
        assert a.dtype == b.dtype, name
        assert a.shape == b.shape, name
        assert np.array_equal(a, b, equal_nan=a.dtype.kind == "f"), name
    assert batched.info.keys() == lone.info.keys()
    for key in lone.info:
        if key not in WALL_CLOCK:
            assert np.array_equal(batched.info[key], lone.info[key]), key
    assert batched.faults == lone.faults
    timing_free = ({k: v for k, v in r.meta.items() if k != "timing"} for r in (batched, lone))
    assert next(timing_free) == next(timing_free)
    assert batched.control_time.shape == lone.control_time.shape
    s1, s2 = qf.metrics.summary(batched), qf.metrics.summary(lone)
    for key in s2:
        if "time" in key and "control" in key:
            continue
        v1, v2 = s1[key], s2[key]
        assert v1 == v2 or (isinstance(v2, float) and math.isnan(v1) and math.isnan(v2)), key


CONTROLLERS = {
    "closed-form": lambda: qf.ClosedFormSwitching(),
    "closed-form-ff-sum": lambda: qf.ClosedFormSwitching(critical="sum", alpha="minimal",
                                                         feedforward=True),
    "qp-exact": lambda: qf.QPSafetyFilter(backend="exact"),
    "qp-exact-estimate": lambda: qf.QPSafetyFilter(backend="exact",
                                                   neighbour_motion="estimate",
                                                   feedforward=True),
    "qp-sampled": lambda: qf.QPSafetyFilter(backend="exact", safety="sampled"),
    "qp-sampled-margin": lambda: qf.QPSafetyFilter(backend="exact", safety="sampled",
                                                   gamma=0.3, margin=0.05),
    # the team QP: one problem and one solver per team of the union
    "qp-central": lambda: qf.CentralisedQP(),
    "qp-central-sampled": lambda: qf.CentralisedQP(safety="sampled", fault_tolerant=True),
}
