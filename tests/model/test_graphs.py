"""The graphs ``G_f``, ``G_c`` and the formation graph ``H = Ē_f ∪ Ē_c`` (paper §II, §V)."""

from __future__ import annotations

import numpy as np
import pytest

import qpformation as qf
from qpformation.controllers import control_step

R, RC = 1.6, 1.3


def test_formation_graph_robots_leaders_setpoints() -> None:
    f = qf.FormationGraph(lead="R3", goal=(4.0, 6.0), edges=[
        ("R3", "R1", (0.0, -1.0)), ("R1", "R2", (-0.6, -0.8)), ("R1", "R4", (0.6, -0.8))])
    assert f.robots == ("R3", "R1", "R2", "R4")
    assert f.leader_of("R3") is None and f.leader_of("R2") == "R1"
    sp = f.setpoints()
    np.testing.assert_allclose(sp["R3"], (4.0, 6.0))
    np.testing.assert_allclose(sp["R1"], (4.0, 5.0))
    np.testing.assert_allclose(sp["R2"], (3.4, 4.2))
    np.testing.assert_allclose(f.setpoints((0.0, 0.0))["R4"], (0.6, -1.8))
    G = f.to_networkx()
    assert set(G.edges) == {("R3", "R1"), ("R1", "R2"), ("R1", "R4")}
    assert G.edges["R1", "R4"]["offset"] == (0.6, -0.8)


def test_setpoints_with_edges_listed_out_of_order() -> None:
    f = qf.FormationGraph(lead="A", goal=(0.0, 0.0), edges=[
        ("B", "C", (1.0, 0.0)), ("A", "B", (0.0, 1.0))])
    np.testing.assert_allclose(f.setpoints()["C"], (1.0, 1.0))


def test_constraint_graph_order_and_labels() -> None:
    cs = [qf.RangeConstraint("R2", "R1"), qf.RangeConstraint("R3", "R2")]
    g = qf.ConstraintGraph(cs)
    assert g.labels == ("R2->R1", "R3->R2") and len(g) == 2 and g[1] is cs[1]
    assert g.robots == {"R1", "R2", "R3"}
    assert set(g.to_networkx().edges) == {("R2", "R1"), ("R3", "R2")}


def _fig3_positions(scenario: qf.Scenario) -> dict[str, tuple[float, float]]:
    """A situation of the Fig. 1 graphs that yields the H of Fig. 3.

    R1 at 1.4 m from R3 (R1->R3 active), R5 at 1.20 m from R3 (R5->R3 inactive),
    R2 and R4 1.4 m apart (both directions active), R5 1.73 m from R4 (R4->R5
    violated). Then R5 is UNSAFE, R1 SAFE, R2, R3, R4 CRITICAL (Fig. 3).
    """
    return {"R3": (0.0, 0.0), "R1": (0.0, -1.4), "R5": (0.9, -0.8), "R2": (-0.8, -2.5),
            "R4": (0.6, -2.5)}


def _g(scenario: qf.Scenario, where: dict[str, tuple[float, float]]) -> np.ndarray:
    """Constraint values by hand: ``‖q_s − q_t‖² − r²``."""
    return np.array([np.sum((np.subtract(where[c.source], where[c.target]))**2) - R**2
                     for c in scenario.constraints])


def test_formation_graph_h_of_fig3() -> None:
    sc = qf.scenarios.paper_fig1()
    where = _fig3_positions(sc)
    g = _g(sc, where)
    H = qf.model.formation_graph_h(sc.formation, sc.constraints, g)
    kinds = {e: d["kind"] for e, d in H.edges.items()}
    # Ē_f: R3->R5 leaves H because R5's constraint R4->R5 is violated
    assert {e for e, k in kinds.items() if k == "formation"} == {
        ("R3", "R1"), ("R1", "R2"), ("R1", "R4")}
    # Ē_c: the active constraints (g >= δ); R5->R3 is not active
    assert {e for e, k in kinds.items() if k == "constraint"} == {
        ("R1", "R3"), ("R2", "R4"), ("R4", "R2"), ("R4", "R5")}
    assert set(H.nodes) == {"R1", "R2", "R3", "R4", "R5"}
    # the modes the paper reads from H's incoming edges, and the controller's modes
    out = control_step(sc, qf.ClosedFormSwitching(), [where[r] for r in sc.robots])
    modes = dict(zip(sc.robots, out.modes.tolist()))
    assert modes == {"R5": qf.Mode.UNSAFE, "R1": qf.Mode.SAFE, "R2": qf.Mode.CRITICAL,
                     "R3": qf.Mode.CRITICAL, "R4": qf.Mode.CRITICAL}
    for r in ("R1", "R2", "R4", "R5"):               # followers: the paper's rule on H
        inc = [H.edges[e]["kind"] for e in H.in_edges(r)]
        paper = (qf.Mode.UNSAFE if "formation" not in inc
                 else qf.Mode.CRITICAL if "constraint" in inc else qf.Mode.SAFE)
        assert modes[r] == paper, r


def test_formation_graph_h_marks_an_edge_in_both_graphs() -> None:
    f = qf.FormationGraph(lead="L", goal=(0.0, 5.0), edges=[("L", "F", (0.0, -1.0))])
    cons = qf.ConstraintGraph([qf.RangeConstraint("L", "F")])   # F keeps L: edge L->F
    H = qf.model.formation_graph_h(f, cons, [-0.5])                 # active, not violated
    assert H.edges["L", "F"]["kind"] == "both"
    H = qf.model.formation_graph_h(f, cons, [0.1])                  # violated: control edge drops
    assert H.edges["L", "F"]["kind"] == "constraint"
    H = qf.model.formation_graph_h(f, cons, [-2.0])                 # inactive
    assert H.edges["L", "F"]["kind"] == "formation"


def test_formation_graph_h_all_safe_is_gf() -> None:
    sc = qf.scenarios.paper_fig1()
    H = qf.model.formation_graph_h(sc.formation, sc.constraints, np.full(len(sc.constraints), -2.0))
    assert set(H.edges) == set(sc.formation.to_networkx().edges)


def test_formation_graph_h_wrong_length() -> None:
    sc = qf.scenarios.paper_fig1()
    with pytest.raises(qf.QPFormationError, match="one value per constraint edge"):
        qf.model.formation_graph_h(sc.formation, sc.constraints, [0.0, 0.0])
