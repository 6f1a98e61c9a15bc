"""Shared test support: the law checkers, the run-comparison helper, the test scenarios.

The checker recomputes, from a :class:`qpformation.SimResult` alone (positions,
leaders, offsets, goal, constraint values), what the paper's law (§V) must have
done at every sample, independently of the controller's code:

- the mode of every robot from the constraints that target it;
- ``∇φ`` (§III) and ``∇g`` of the range constraints (§IV, ``∂g/∂q_target = 2(q_t − q_s)``);
- ``∇φ·u ≤ 0`` in SAFE and CRITICAL (the Lyapunov argument after eq. 6), applied
  velocities included;
- ``α`` of eq. 5 obeys eq. 6: ``0 < α ≤ α_max`` and ``α < ‖∇φ‖²/|∇φ·∇g*|`` when
  ``∇φ·∇g* < 0``; NaN outside CRITICAL;
- the command itself: eq. 3 (SAFE), eq. 4 (UNSAFE, sum of active gradients),
  eq. 5 (CRITICAL, nearest boundary ``g*``).

With feedforward (perfect sensing: the estimate ``f`` of a leader's velocity is
the finite difference of its positions, zero at the first sample) the commands are
those plus ``f`` in SAFE and CRITICAL, except where ``info["feedforward_dropped"]``;
eq. 6 is checked with ``‖∇φ‖² − max(0, ∇φ·f)/k`` in place of ``‖∇φ‖²``; ``∇φ·u ≤ 0``
is checked in CRITICAL (in SAFE, §III's ``−k∇φ + f`` has no ``α``, and what is
checked is ``∇φ·(u − f) = −k‖∇φ‖²``); a drop is checked to be needed
(``∇φ·f ≥ k‖∇φ‖²``).

A second checker, :func:`check_sampled`, asserts the sampled QP filter's invariant
(``g ≤ 0`` at every sample) and that the robots it leaves alone get eq. 3.
:func:`non_timing` is how the runner's tests compare two executions of an experiment.

:mod:`.qp_problems` holds QPs with known answers and :mod:`.worlds` the test scenarios
among obstacles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

import qpformation as qf

# relative rounding allowance of a float64 dot product of O(1) terms
RTOL = 1e-9


@dataclass(frozen=True)
class LawReport:
    """Facts measured by the checker on one run."""

    steps: int
    robot_steps: dict[str, int]          # samples per mode over all robots
    max_descent: float                   # largest ∇φ·u over SAFE/CRITICAL samples
    min_alpha_margin: float              # smallest ‖∇φ‖²/|∇φ·∇g*| − α where it applies


def potential_gradients(result: qf.SimResult) -> np.ndarray:
    """``∇φ`` of every robot at every sample (T, n, 2) [m], from the result alone (§III)."""
    q = result.positions
    grad = q - q[:, result.leader] - result.offset            # q̄^d − q̄ = q − (q_j + offset)
    grad[:, result.lead] = q[:, result.lead] - result.goal    # lead: ∇½‖q − q_goal‖²
    return grad


def range_gradients(result: qf.SimResult) -> np.ndarray:
    """``∂g/∂q_target = 2(q_target − q_source)`` of every range edge (T, m, 2) [m]."""
    q = result.positions
    return 2.0 * (q[:, result.target] - q[:, result.source])


def expected_modes(result: qf.SimResult) -> np.ndarray:
    """Each robot's mode (T, n) from the constraint values alone (§V, as design.md reads it)."""
    g, delta = result.constraint_values, result.delta
    T, n = result.modes.shape
    modes = np.zeros((T, n), dtype=np.int8)
    for e, j in enumerate(result.target):
        level = np.where(g[:, e] >= 0, 2, np.where(g[:, e] >= delta[e], 1, 0))
        modes[:, j] = np.maximum(modes[:, j], level)
    return modes


def check_law(result: qf.SimResult, gain: float, alpha_max: float = 1.0,
              beta: float = 0.9) -> LawReport:
    """Assert eqs. 3–6 and ``∇φ·u ≤ 0`` at every sample of a closed-form run."""
    assert all(result.meta["is_range"]), "the checker derives ∇g for range constraints only"
    params = result.meta["controller"]["params"]
    assert params.get("alpha", "bound") == "bound"
    k = gain
    modes = result.modes
    np.testing.assert_array_equal(modes, expected_modes(result))
    gphi = potential_gradients(result)
    pp = np.einsum("tij,tij->ti", gphi, gphi)
    u = result.commands
    crit = modes == qf.Mode.CRITICAL
    ffa = np.zeros_like(u)                      # the feedforward each command carries
    if params.get("feedforward", False):
        assert result.meta["scenario"].get("sensing") is None, "perfect sensing only"
        q = result.positions
        f = np.zeros_like(q)
        f[1:] = (q[1:, result.leader] - q[:-1, result.leader]) / result.dt
        f[:, result.lead] = 0.0
        dropped = result.info["feedforward_dropped"]
        assert not np.any(dropped & ~crit), "feedforward dropped outside CRITICAL"
        push = np.einsum("tij,tij->ti", gphi, f)
        assert np.all(push[dropped] >= k * pp[dropped] * (1 - RTOL)), \
            "feedforward dropped where an α of eq. 6 keeps ∇φ·u ≤ 0 with it"
        carries = (modes != qf.Mode.UNSAFE) & ~dropped
        ffa[carries] = f[carries]
    else:
        assert "feedforward_dropped" not in result.info
    push = np.maximum(np.einsum("tij,tij->ti", gphi, ffa), 0.0)       # max(0, ∇φ·f)
    room = pp - push / k                        # eq. 6's ‖∇φ‖², less the feedforward's push
    descent = np.einsum("tij,tij->ti", gphi, u)
    moving = np.einsum("tij,tij->ti", gphi, result.velocities)
    relative = np.einsum("tij,tij->ti", gphi, u - ffa)   # φ̇ if f is the leader's velocity
    ok = modes != qf.Mode.UNSAFE
    own = crit | (ok & ~ffa.any(axis=-1))       # where ∇φ·u ≤ 0 is the law's promise
    # φ never increases through the robot's own motion (SAFE, CRITICAL)
    assert np.all(descent[own] <= 0.0), f"∇φ·u > 0: max {descent[own].max()}"
    assert np.all(moving[own] <= 0.0), f"∇φ·v > 0: max {moving[own].max()}"
    # and at the rate eq. 6 with margin β guarantees: ∇φ·u ≤ −(1−β)(k‖∇φ‖² − max(0, ∇φ·f))
    assert np.all(descent[own] <= -(1 - beta) * k * room[own] * (1 - RTOL))
    # relative to the leader's motion: ∇φ·(u − f) ≤ −k(1−β)‖∇φ‖²
    assert np.all(relative[ok] <= -k * (1 - beta) * pp[ok] * (1 - RTOL))

    g, delta = result.constraint_values, result.delta
    ggrad = range_gradients(result)
    active = g >= delta
    alpha = result.alpha
    assert np.all(np.isnan(alpha[~crit])), "α recorded outside CRITICAL"
    a = alpha[crit]
    assert np.all(np.isfinite(a)) and np.all(a > 0) and np.all(a <= alpha_max), \
        "α outside (0, α_max] (eq. 5)"

    T, n = modes.shape
    margin = np.inf
    for i in range(n):
        rows = np.flatnonzero(result.target == i)
        u_i = u[:, i]
        # SAFE: eq. 3
        s = modes[:, i] == qf.Mode.SAFE
        np.testing.assert_allclose(u_i[s], -k * gphi[s, i] + ffa[s, i], rtol=RTOL, atol=1e-12)
        if len(rows) == 0:
            assert not np.any(modes[:, i] != qf.Mode.SAFE)
            continue
        # UNSAFE: eq. 4, the sum of the active gradients
        us = modes[:, i] == qf.Mode.UNSAFE
        total = np.einsum("te,tej->tj", active[:, rows].astype(float), ggrad[:, rows])
        np.testing.assert_allclose(u_i[us], -k * total[us], rtol=RTOL, atol=1e-12)
        # CRITICAL: eq. 5 with the nearest boundary; eq. 6 for α
        c = np.flatnonzero(modes[:, i] == qf.Mode.CRITICAL)
        if len(c) == 0:
            continue
        gc = np.where(active[c][:, rows], g[c][:, rows], -np.inf)
        nearest = gc == gc.max(axis=1, keepdims=True)          # ties: any nearest edge
        fits = np.zeros((len(c),), dtype=bool)
        for col, e in enumerate(rows):
            gs = ggrad[c, e]
            dot = np.einsum("tj,tj->t", gphi[c, i], gs)
            law = -k * (alpha[c, i, None] * gs + gphi[c, i]) + ffa[c, i]
            same = np.all(np.isclose(u_i[c], law, rtol=RTOL, atol=1e-12), axis=1)
            neg = dot < 0
            bound = np.where(neg, room[c, i] / np.where(neg, -dot, 1.0), np.inf)
            obeys = alpha[c, i] < bound                                       # eq. 6
            good = nearest[:, col] & same & obeys
            fits |= good
            if np.any(good & neg):
                margin = min(margin, float(np.min((bound - alpha[c, i])[good & neg])))
        assert np.all(fits), (
            f"robot {result.robots[i]}: at t = {result.t[c[~fits]][:5]} the command is not "
            "eq. 5 with a nearest active constraint and an α obeying eq. 6")
    counts = {m.name: int(np.sum(modes == m)) for m in qf.Mode}
    return LawReport(T, counts, float(descent[own].max()) if own.any() else -np.inf, margin)


@dataclass(frozen=True)
class SafetyReport:
    """Facts measured by :func:`check_sampled` on one run."""

    steps: int
    max_g: float                      # largest g over every edge and sample
    filtered: int                     # robot-samples that had a QP
    scaled: int                       # robot-samples the scale-back shortened


def check_sampled(result: qf.SimResult, gain: float = 1.0, exact_views: bool | None = None
                  ) -> SafetyReport:
    """Assert the sampled filter's guarantee and its SAFE-law fidelity at every sample.

    From the result alone: every constraint that starts with ``g ≤ 0`` has ``g ≤ 0`` at
    every later sample (the true ``g``, whatever the faults); a robot the filter did
    not touch (status SKIPPED) was commanded eq. 3, ``−k∇φ``, exactly as the
    closed-form law would command it (checked where the views are exact: perfect
    sensing and no fault that touches sensing, unless ``exact_views`` says otherwise).
    """
    if exact_views is None:
        exact_views = (result.meta["scenario"].get("sensing") is None and not any(
            f["type"] in ("Fail", "SensorDropout") for f in result.faults))
    g = result.constraint_values
    start_ok = g[0] <= 0
    bad = np.argwhere(g[:, start_ok] > 0)
    assert len(bad) == 0, (
        f"g > 0 on {result.constraint_labels[int(np.flatnonzero(start_ok)[bad[0][1]])]} "
        f"at t = {result.t[bad[0][0]]}: {g[bad[0][0], np.flatnonzero(start_ok)[bad[0][1]]]}")
    status = result.info["status"]
    skipped = status == int(qf.qp.QPStatus.SKIPPED)
    assert result.meta["controller"]["params"].get("feedforward", False) is False
    if exact_views:
        np.testing.assert_allclose(result.commands[skipped],
                                   -gain * potential_gradients(result)[skipped],
                                   rtol=RTOL, atol=1e-12)
    scale = result.info.get("scale")
    scaled = int((scale < 1).sum()) if scale is not None else 0
    return SafetyReport(len(result.t), float(g.max()) if g.size else -np.inf,
                        int((~skipped).sum()), scaled)


def non_timing(runs: pd.DataFrame) -> pd.DataFrame:
    """``runs.csv`` rows without the wall-clock columns, sorted by run.

    The columns dropped are those that name wall-clock time
    (:data:`qpformation.experiment.TIMING_COLUMNS`): the only ones that differ between
    two executions of the same run.
    """
    from qpformation.experiment import TIMING_COLUMNS

    out = runs.drop(columns=[c for c in TIMING_COLUMNS if c in runs.columns])
    return out.sort_values(["instance", "controller"]).reset_index(drop=True)
