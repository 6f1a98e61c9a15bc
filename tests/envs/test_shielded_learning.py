"""Notebook 06, run short: the unshielded learner breaks constraints, the shielded one never."""

from __future__ import annotations

import runpy
from pathlib import Path

import matplotlib
import numpy as np
import pytest

pytest.importorskip("gymnasium", reason="the 'envs' extra is not installed")

matplotlib.use("Agg")

SOURCE = Path(__file__).resolve().parents[2] / "notebooks" / "src" / "06_shielded_learning.py"


def test_training_with_the_sampled_shield_has_no_violation_at_any_step(monkeypatch):
    import matplotlib.pyplot as plt

    monkeypatch.setenv("QPFORMATION_SHORT", "1")
    ns = runpy.run_path(str(SOURCE), run_name="notebook_06")
    plt.close("all")
    history, runs = ns["history"], ns["runs"]
    shielded, free = history["shield: sampled"], history["no shield"]
    assert len(shielded["violations"]) == ns["ITERATIONS"]
    assert shielded["violations"].sum() == 0 and shielded["max_g"].max() <= 0.0
    assert free["violations"].sum() > 0 and free["max_g"].max() > 0.0
    assert np.isfinite(shielded["return"]).all() and np.isfinite(free["return"]).all()
    for (_, shield), (result, total, cost, _, frame) in runs.items():
        assert np.isfinite(total) and frame.shape == (480, 480, 3)
        if shield == "sampled":
            assert cost == 0 and result.constraint_values.max() <= 0.0
    assert runs[("shield: sampled", None)][2] > 0          # the shield, not the policy
