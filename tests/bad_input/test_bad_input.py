"""Bad input: each case raises a ``qf.QPFormationError`` that is also a ``ValueError``
(or a ``TypeError`` for a wrong type), with a message naming the culprit. One test per case.
"""

from __future__ import annotations

import math
import re
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import qpformation as qf
from qpformation.controllers import control_step

GOAL = (0.0, 6.0)
LINE = [("R1", "R2", (0.0, -1.0)), ("R2", "R3", (0.0, -1.0))]
START = {"R1": (0.0, 0.0), "R2": (0.0, -1.0), "R3": (0.0, -2.0)}


def rejects(call: Callable[[], Any], *names: str, kind: type = ValueError) -> str:
    """Assert ``call`` raises a QPFormationError of ``kind`` whose message names ``names``."""
    with pytest.raises(qf.QPFormationError) as info:
        call()
    err = info.value
    assert isinstance(err, kind), f"{type(err).__name__} is not a {kind.__name__}"
    msg = str(err)
    for name in names:
        assert name in msg, f"message {msg!r} does not name {name!r}"
    return msg


def line_constraints(**kw: float) -> qf.ConstraintGraph:
    return qf.ConstraintGraph([qf.RangeConstraint("R2", "R1", **kw),
                               qf.RangeConstraint("R3", "R2", **kw)])


def scenario(**changes: Any) -> qf.Scenario:
    kw: dict[str, Any] = dict(formation=qf.FormationGraph(lead="R1", goal=GOAL, edges=LINE),
                              constraints=line_constraints(), initial=dict(START))
    kw.update(changes)
    return qf.Scenario(**kw)


def test_valid_scenario_builds() -> None:
    assert scenario().robots == ("R1", "R2", "R3")


# ------------------------------------------------------------------ graphs


def test_cycle_in_formation_graph() -> None:
    msg = rejects(lambda: qf.FormationGraph(lead="A", goal=GOAL, edges=[
        ("A", "B", (0.0, -1.0)), ("C", "D", (0.0, -1.0)), ("D", "C", (0.0, 1.0))]),
        "cycle")
    assert re.search(r"C -> D -> C|D -> C -> D", msg), msg


def test_two_lead_robots() -> None:
    rejects(lambda: qf.FormationGraph(lead="A", goal=GOAL, edges=[
        ("A", "B", (0.0, -1.0)), ("C", "D", (0.0, -1.0))]), "lead", "'C'")


def test_robot_with_two_leaders() -> None:
    rejects(lambda: qf.FormationGraph(lead="A", goal=GOAL, edges=[
        ("A", "B", (0.0, -1.0)), ("A", "C", (1.0, 0.0)), ("C", "B", (0.0, -1.0))]),
        "'B'", "two leaders", "'A'", "'C'")


def test_lead_with_a_leader() -> None:
    rejects(lambda: qf.FormationGraph(lead="A", goal=GOAL, edges=[
        ("A", "B", (0.0, -1.0)), ("B", "A", (0.0, 1.0))]), "'A'")


def test_robot_in_no_graph() -> None:
    rejects(lambda: scenario(initial={**START, "R9": (5.0, 5.0)}), "'R9'", "no graph")


def test_robot_in_constraint_graph_only() -> None:
    cons = qf.ConstraintGraph([*line_constraints(), qf.RangeConstraint("R9", "R3")])
    rejects(lambda: scenario(constraints=cons, initial={**START, "R9": (0.0, -2.5)}), "'R9'")


def test_constraint_edge_naming_unknown_robot() -> None:
    cons = qf.ConstraintGraph([*line_constraints(), qf.RangeConstraint("X", "R3")])
    rejects(lambda: scenario(constraints=cons), "X->R3", "'X'")


def test_formation_robot_without_position() -> None:
    start = dict(START)
    del start["R3"]
    rejects(lambda: scenario(initial=start), "'R3'")


def test_constraint_from_robot_to_itself() -> None:
    rejects(lambda: qf.RangeConstraint("R2", "R2"), "R2->R2", "itself")


def test_user_constraint_from_robot_to_itself() -> None:
    rejects(lambda: qf.ConvexConstraint("R1", "R1", g=lambda a, b: 0.0,
                                        grad_source=lambda a, b: a, grad_target=lambda a, b: b),
            "R1->R1")


# ------------------------------------------------------------------ constraints


@pytest.mark.parametrize("critical_radius", [1.3, 1.5], ids=["equal", "larger"])
def test_critical_radius_not_below_radius(critical_radius: float) -> None:
    rejects(lambda: qf.RangeConstraint("R2", "R1", radius=1.3, critical_radius=critical_radius),
            "R2->R1", "critical_radius", "radius")


@pytest.mark.parametrize("radius", [-1.6, 0.0])
def test_nonpositive_radius(radius: float) -> None:
    rejects(lambda: qf.RangeConstraint("R2", "R1", radius=radius, critical_radius=1.0),
            "R2->R1", "radius")


def test_nan_radius() -> None:
    rejects(lambda: qf.RangeConstraint("R2", "R1", radius=math.nan), "R2->R1", "radius", "NaN")


def test_negative_critical_radius() -> None:
    rejects(lambda: qf.RangeConstraint("R2", "R1", radius=1.6, critical_radius=-1.0),
            "R2->R1", "critical_radius")


def test_radius_of_wrong_type() -> None:
    rejects(lambda: qf.RangeConstraint("R2", "R1", radius="1.6"),  # type: ignore[arg-type]
            "radius", kind=TypeError)


def test_user_constraint_nonnegative_threshold() -> None:
    rejects(lambda: qf.ConvexConstraint("R1", "R2", g=lambda a, b: 0.0,
                                        grad_source=lambda a, b: a, grad_target=lambda a, b: b,
                                        threshold=0.0), "R1->R2", "threshold")


def test_user_constraint_without_callable() -> None:
    not_callable: Any = None
    rejects(lambda: qf.ConvexConstraint("R1", "R2", g=lambda a, b: 0.0,
                                        grad_source=not_callable, grad_target=lambda a, b: b),
            "R1->R2", "grad_source", kind=TypeError)


# ------------------------------------------------------------------ positions


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
def test_non_finite_initial_position(bad: float) -> None:
    rejects(lambda: scenario(initial={**START, "R2": (0.0, bad)}), "'R2'")


def test_non_finite_goal() -> None:
    rejects(lambda: qf.FormationGraph(lead="R1", goal=(math.nan, 6.0), edges=LINE), "goal")


def test_non_finite_offset() -> None:
    rejects(lambda: qf.FormationGraph(lead="R1", goal=GOAL, edges=[
        ("R1", "R2", (0.0, math.inf)), ("R2", "R3", (0.0, -1.0))]), "R1->R2", "offset")


@pytest.mark.parametrize("bad", [math.nan, math.inf], ids=["nan", "inf"])
def test_non_finite_positions_in_control_step(bad: float) -> None:
    q = np.array(list(START.values()))
    q[2, 0] = bad
    rejects(lambda: control_step(scenario(), qf.ClosedFormSwitching(), q), "'R3'")


def test_wrong_shape_positions_in_control_step() -> None:
    rejects(lambda: control_step(scenario(), qf.ClosedFormSwitching(), np.zeros((2, 2))),
            "positions", "(3, 2)")


def test_setpoints_violating_condition_one() -> None:
    edges = [("R1", "R2", (0.0, -1.0)), ("R2", "R3", (0.0, -1.7))]
    msg = rejects(lambda: scenario(formation=qf.FormationGraph(lead="R1", goal=GOAL,
                                                               edges=edges),
                                   initial={**START, "R3": (0.0, -1.5)}),
                  "condition (1)", "R3->R2", "1.700")
    assert "R2->R1" not in msg          # the edge that holds is not blamed


# ------------------------------------------------------------------ timing, gain, faults


@pytest.mark.parametrize("dt", [0.0, -0.05])
def test_nonpositive_dt(dt: float) -> None:
    rejects(lambda: scenario(dt=dt), "dt")


@pytest.mark.parametrize("duration", [0.0, -1.0])
def test_nonpositive_duration(duration: float) -> None:
    rejects(lambda: scenario(duration=duration), "duration")


def test_nan_dt() -> None:
    rejects(lambda: scenario(dt=math.nan), "dt")


@pytest.mark.parametrize("gain", [0.0, -1.0, math.nan])
def test_nonpositive_gain(gain: float) -> None:
    rejects(lambda: qf.ClosedFormSwitching(gain=gain), "gain")


def test_gain_of_wrong_type() -> None:
    rejects(lambda: qf.ClosedFormSwitching(gain="1"), "gain", kind=TypeError)  # type: ignore[arg-type]


@pytest.mark.parametrize("field,value", [("alpha_max", 1.5), ("alpha_max", 0.0),
                                         ("beta", 1.0), ("critical", "all")])
def test_bad_controller_options(field: str, value: Any) -> None:
    rejects(lambda: qf.ClosedFormSwitching(**{field: value}), field)


def test_fault_on_unknown_robot() -> None:
    rejects(lambda: scenario(faults=[qf.Stop("R9", start=1.0, duration=2.0)]), "'R9'", "Stop")


def test_fault_with_negative_duration() -> None:
    rejects(lambda: qf.Stop("R3", start=15.0, duration=-7.0), "'R3'", "duration")


def test_fault_with_negative_start() -> None:
    rejects(lambda: qf.Slow("R3", factor=0.5, start=-1.0, duration=1.0), "'R3'", "start")


def test_slow_factor_out_of_range() -> None:
    rejects(lambda: qf.Slow("R3", factor=1.5), "'R3'", "factor")


def test_max_speed_nonpositive() -> None:
    rejects(lambda: qf.SingleIntegrator(max_speed=0.0), "max_speed")


def test_simulate_wrong_types() -> None:
    rejects(lambda: qf.simulate("paper", qf.ClosedFormSwitching()),  # type: ignore[arg-type]
            "Scenario", kind=TypeError)
    rejects(lambda: qf.simulate(scenario(), object()),  # type: ignore[arg-type]
            "controller", kind=TypeError)


# ------------------------------------------------------------------ allowed, with a warning


def test_unsafe_start_is_allowed_and_warns(law_checker) -> None:
    with pytest.warns(qf.errors.UnsafeStartWarning, match="R1->R2|R2->R1") as rec:
        s = scenario(initial={**START, "R2": (0.0, -1.8)}, duration=10.0)
    assert any("'R1'" in str(w.message) for w in rec)
    # the UNSAFE law (eq. 4) is the way back: the violated constraint is kept again
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = qf.simulate(s, qf.ClosedFormSwitching(gain=1.0))
    law_checker(r, gain=1.0)
    e = r.constraint_labels.index("R2->R1")
    assert r.constraint_values[0, e] >= 0
    assert r.modes[0, r.robots.index("R1")] == qf.Mode.UNSAFE
    back = np.flatnonzero(r.constraint_values[:, e] < 0)
    assert len(back) and np.all(r.constraint_values[back[0]:, e] < 0)


def test_sensing_that_is_not_a_sensing_model_is_a_type_error():
    with pytest.raises(qf.QPFormationError, match="Scenario.sensing") as err:
        qf.scenarios.paper_line(sensing={"noise_std": 0.02})
    assert isinstance(err.value, TypeError)
