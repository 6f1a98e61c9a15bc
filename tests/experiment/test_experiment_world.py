"""The experiment format's world table and obstacle/collision constraints."""

from __future__ import annotations

import numpy as np
import pytest
from support.worlds import corridor

import qpformation as qf
from qpformation.experiment import SHIPPED_DIR, load_experiment, parse_experiment

HEAD = """
[experiment]
name = "w"
[[controllers]]
name = "closed-form"
"""


def test_the_shipped_corridor_is_the_corridor_scenario() -> None:
    ex = load_experiment(SHIPPED_DIR / "corridor.toml")
    sc = ex.scenario(0)
    ref = corridor()
    assert sc.network.navigation[0] == ref.network.navigation[0]
    assert sorted(c.label for c in sc.constraints) == sorted(c.label for c in ref.constraints)
    ctrl = qf.QPSafetyFilter(gain=1.0, safety="sampled")
    a, b = qf.simulate(sc, ctrl), qf.simulate(ref, ctrl)
    np.testing.assert_allclose(a.positions, b.positions, atol=1e-9)
    assert a.constraint_values.max() <= 0.0
    assert {"closed-form", "qp-exact", "qp-osqp", "qp-exact:sampled"} <= {
        c.label for c in ex.controllers}


def test_a_world_on_a_builtin_with_keep_out() -> None:
    ex = parse_experiment(HEAD + """
[scenario]
builtin = "paper_line"
[scenario.world]
bounds = [[0.0, 3.0], 6.0]
obstacles = [[[1.0, 3.0], 0.5]]
kappa = 4.0
keep_out = 0.2
""")
    sc = ex.scenario(0)
    nav = sc.network.navigation[0]
    assert nav.kappa == 4.0 and nav.world.obstacles == (((1.0, 3.0), 0.5),)
    obs = [c for c in sc.constraints if isinstance(c, qf.ObstacleConstraint)]
    assert sorted(c.robot for c in obs) == ["R1", "R2", "R3"]
    assert all(c.critical_radius == pytest.approx(0.7) for c in obs)


FULL = HEAD + """
[scenario.formation]
lead = "R1"
goal = [0.0, 5.0]
edges = [["R1", "R2", [0.0, -1.0]]]
[scenario.initial]
R1 = [0.0, 0.0]
R2 = [0.0, -1.0]
"""


@pytest.mark.parametrize("extra, match", [
    ('[[scenario.constraints]]\ntype = "obstacle"\nrobot = "R2"\ncenter = [2.0, 0.0]\n'
     'radius = 0.5\ncritical_radius = 0.4\n',
     r"scenario.constraints\[0\]: .*critical_radius \(0.4\) must be larger"),
    ('[[scenario.constraints]]\ntype = "collision"\nsource = "R1"\ntarget = "R9"\n'
     'min_distance = 0.3\ncritical_distance = 0.5\n',
     r"scenario.constraints\[0\].target: unknown robot 'R9'"),
    ('[[scenario.constraints]]\ntype = "collision"\nsource = "R1"\ntarget = "R2"\n'
     'min_distance = 0.3\ncritical = 0.5\n', r"scenario.constraints\[0\].critical: unknown key"),
    ('[scenario.world]\nbounds = [[0.0, 0.0], 8.0]\nobstacles = [[[0.0, 2.0], 0.5], '
     '[[0.5, 2.0], 0.5]]\n', r"scenario.world: .*obstacles 0 and 1 overlap"),
    ('[scenario.world]\nbounds = [[0.0, 0.0], 8.0]\nobstacles = [[[0.0, 5.0], 0.5]]\n',
     r"scenario.world: .*goal .* not in the free space"),
    ('[scenario.world]\nbounds = [[0.0, 0.0], 8.0]\nobstacles = [[[0.0, -1.0], 0.3]]\n',
     r"robot 'R2' starts at"),
    ('[scenario.world]\nbounds = [0.0, 8.0]\n', r"scenario.world.bounds\[0\]"),
    ('[scenario.world]\nbounds = [[0.0, 0.0], 8.0]\nkappa = -1.0\n',
     r"scenario.world.kappa: must be > 0"),
])
def test_bad_world_and_constraints_are_named(extra: str, match: str) -> None:
    with pytest.raises(qf.errors.ExperimentError, match=match):
        parse_experiment(FULL + extra).scenario(0)
