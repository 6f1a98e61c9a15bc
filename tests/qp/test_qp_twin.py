"""The paper filter and its closed-form twin on every shipped experiment.

``QPSafetyFilter(safety="paper")`` with one active constraint is eq. 5 with the
smallest α that keeps ``ġ ≤ 0`` (``docs/design.md``, *The QP filter with the paper's
condition*), which is
``ClosedFormSwitching(alpha="minimal")``; with no active constraint both are eq. 3.
So the two runs of any scenario agree until some robot has two active constraints
or is UNSAFE (where the laws differ by design: eq. 4 against the filter's recovery).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import qpformation as qf
from qpformation.controllers import control_step
from qpformation.experiment import SHIPPED_DIR, load_experiment

EXPERIMENTS = sorted(SHIPPED_DIR.glob("*.toml"))


def _first_divergence(run: qf.SimResult) -> int:
    """The first sample at which a robot has two active constraints or is UNSAFE.

    Active in the true positions, or, for the filter's run, in the robot's own views
    (with noisy sensing the two differ): the filter's QP then has more than one
    constraint row beside the positivity row (``info["rows"] >= 3``).
    """
    active = run.constraint_values >= run.delta
    n = len(run.robots)
    count = np.zeros((len(run.t), n), dtype=int)
    for e, j in enumerate(run.target):
        count[:, j] += active[:, e]
    bad = (count >= 2).any(axis=1) | (run.modes == qf.Mode.UNSAFE).any(axis=1)
    if "rows" in run.info:
        bad |= (np.asarray(run.info["rows"]) >= 3).any(axis=1)
    hit = np.flatnonzero(bad)
    return int(hit[0]) if len(hit) else len(run.t) - 1


@pytest.mark.parametrize("path", EXPERIMENTS, ids=[p.stem for p in EXPERIMENTS])
def test_paper_filter_is_the_minimal_alpha_law_while_one_row_at_most(path):
    exp = load_experiment(path)
    critical = 0
    for i in range(min(exp.instances, 3)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", qf.QPFormationWarning)
            sc = exp.scenario(i)
        seed = exp.seed_of(i)
        if sc.collisions is not None:     # a crowd: neither law keeps every pair apart
            for law in (qf.ClosedFormSwitching(alpha="minimal"), qf.QPSafetyFilter()):
                with pytest.raises(qf.InvalidInputError, match="does not keep"):
                    qf.simulate(sc, law, seed=seed)
            return
        cf = qf.simulate(sc, qf.ClosedFormSwitching(alpha="minimal"), seed=seed)
        qp = qf.simulate(sc, qf.QPSafetyFilter(), seed=seed)
        k = min(_first_divergence(cf), _first_divergence(qp))
        np.testing.assert_allclose(qp.positions[:k + 1], cf.positions[:k + 1], rtol=0,
                                   atol=1e-9, err_msg=f"{path.stem} instance {i}")
        np.testing.assert_array_equal(qp.modes[:k + 1], cf.modes[:k + 1])
        # positions and modes at sample k come from the commands before it; the
        # commands (and α) at k are those of the divergence itself, different by design
        crit = qp.modes[:k] == qf.Mode.CRITICAL
        critical += int(crit.sum())
        np.testing.assert_allclose(qp.alpha[:k][crit], cf.alpha[:k][crit],
                                   rtol=0, atol=1e-9)
    # the stretch compared is not only SAFE samples, in the line experiments at least
    if path.stem in ("paper", "failure", "paper_car", "paper_car_sensing"):
        assert critical > 0


def test_minimal_alpha_can_exceed_one_and_sit_on_eq6s_bound():
    """What the twin is not: eq. 6 asks for α ≤ α_max = 1 and the strict bound."""
    sc = qf.scenarios.paper_line(n=2, stop_robot=None)
    net = sc.network
    q = np.array([[0.0, 0.0], [0.0, -1.4]])          # lead at the origin, follower behind
    out = control_step(sc, qf.QPSafetyFilter(), q)
    twin = control_step(sc, qf.ClosedFormSwitching(alpha="minimal"), q)
    assert out.alpha[0] == pytest.approx(twin.alpha[0], abs=1e-12)
    assert out.alpha[0] == pytest.approx(6.0 / 2.8, rel=1e-12)    # 2.143 > 1
    gphi = q[0] - net.goal
    gg = 2 * (q[0] - q[1])
    bound = gphi @ gphi / abs(gphi @ gg)                          # eq. 6, antiparallel
    assert out.alpha[0] == pytest.approx(bound, rel=1e-12)
    default = control_step(sc, qf.ClosedFormSwitching(), q)
    assert 0 < default.alpha[0] <= 1.0 and default.alpha[0] < bound
