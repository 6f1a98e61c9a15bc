"""The orca controller: ORCA through pyrvo, in the same runner, and its bad input."""

from __future__ import annotations

import builtins

import numpy as np
import pytest

import qpformation as qf
from qpformation.controllers import OrcaController, make_controller
from qpformation.errors import MissingExtraError

pytest.importorskip("pyrvo")   # the orca extra; its absence is tested below without it


def _head_on():
    trees = [qf.FormationGraph(lead="A", goal=(10.0, 0.0)),
             qf.FormationGraph(lead="B", goal=(-5.0, 0.001))]
    return qf.Scenario(trees, [], {"A": (0.0, 0.0), "B": (5.0, 0.001)},
                       robot=qf.SingleIntegrator(1.0), dt=0.05, duration=10.0,
                       collisions=qf.Collisions(0.4, 0.6))


def test_orca_passes_two_robots_by_each_other_and_both_arrive():
    r = qf.simulate(_head_on(), make_controller("orca"))
    gap = np.linalg.norm(r.positions[:, 0] - r.positions[:, 1], axis=1)
    assert gap.min() > 0.39                     # ORCA's discs, radius d / 2 (float32)
    assert np.linalg.norm(r.positions[-1] - r.goal, axis=1).max() < 0.5


def test_without_orca_the_robots_run_into_each_other():
    """The test above can fail: the nominal alone takes them through each other."""
    r = qf.simulate(_head_on().replace(collisions=None), qf.QPSafetyFilter(safety="sampled"))
    gap = np.linalg.norm(r.positions[:, 0] - r.positions[:, 1], axis=1)
    assert gap.min() < 0.1


def test_the_agents_radius_is_half_the_collision_distance():
    net = _head_on().network
    assert OrcaController().agent_radius(net) == 0.2
    assert OrcaController(radius=0.3).agent_radius(net) == 0.3


def test_orca_is_seeded():
    a = qf.simulate(_head_on(), OrcaController(seed=3))
    b = qf.simulate(_head_on(), OrcaController(seed=3))
    np.testing.assert_array_equal(a.positions, b.positions)


@pytest.mark.parametrize("kw, culprit", [
    ({"neighbor_dist": 0.0}, "neighbor_dist"), ({"max_neighbors": 0}, "max_neighbors"),
    ({"time_horizon": -1.0}, "time_horizon"), ({"radius": 0.0}, "radius"),
    ({"perturbation": -1.0}, "perturbation"), ({"seed": -1}, "seed"), ({"gain": 0.0}, "gain")])
def test_bad_orca_parameters_are_named(kw, culprit):
    with pytest.raises(qf.InvalidInputError, match=culprit):
        OrcaController(**kw)


def test_orca_without_pyrvo_names_the_install_command(monkeypatch):
    real = builtins.__import__

    def no_pyrvo(name, *args, **kwargs):
        if name == "pyrvo":
            raise ImportError("No module named 'pyrvo'", name="pyrvo")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pyrvo)
    with pytest.raises(MissingExtraError, match=r"pip install 'qpformation\[orca\]'"):
        make_controller("orca")
