"""Bad input through the Python API, second round: user callables and unchecked parameters.

Each case raises a ``qf.QPFormationError`` that is also a ``ValueError`` (or a
``TypeError`` for a wrong type), with a message naming the culprit. One test per case.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import qpformation as qf

GOAL = (0.0, 6.0)
LINE = [("R1", "R2", (0.0, -1.0)), ("R2", "R3", (0.0, -1.0))]
START = {"R1": (0.0, 0.0), "R2": (0.0, -1.0), "R3": (0.0, -2.0)}


def rejects(call: Callable[[], Any], *names: str, kind: type = ValueError) -> qf.QPFormationError:
    """Assert ``call`` raises a QPFormationError of ``kind`` whose message names ``names``."""
    with pytest.raises(qf.QPFormationError) as info:
        call()
    err = info.value
    assert isinstance(err, kind), f"{type(err).__name__} is not a {kind.__name__}"
    msg = str(err)
    for name in names:
        assert name in msg, f"message {msg!r} does not name {name!r}"
    return err


def scenario(**changes: Any) -> qf.Scenario:
    kw: dict[str, Any] = dict(
        formation=qf.FormationGraph(lead="R1", goal=GOAL, edges=LINE),
        constraints=qf.ConstraintGraph([qf.RangeConstraint("R2", "R1"),
                                        qf.RangeConstraint("R3", "R2")]),
        initial=dict(START), duration=1.0)
    kw.update(changes)
    return qf.Scenario(**kw)


# ------------------------------------------------------------------ user constraint functions


def _g(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.dot(b - a, b - a) - 1.6**2)


def _grad_s(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return -2.0 * (b - a)


def _grad_t(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return 2.0 * (b - a)


class UserBug(Exception):
    """An exception of the user's own."""


def _raises(a: np.ndarray, b: np.ndarray) -> Any:
    raise UserBug("division by the user's zero")


def user_scenario(**functions: Any) -> qf.Scenario:
    """A line whose first edge is a user constraint (a range constraint written by hand)."""
    kw: dict[str, Any] = dict(g=_g, grad_source=_grad_s, grad_target=_grad_t, threshold=-0.87)
    kw.update(functions)
    return scenario(constraints=[qf.ConvexConstraint("R2", "R1", **kw),
                                 qf.RangeConstraint("R3", "R2")])


def test_user_constraint_written_correctly_builds_and_runs() -> None:
    r = qf.simulate(user_scenario(), qf.ClosedFormSwitching())
    assert np.isfinite(r.constraint_values).all()


@pytest.mark.parametrize("fname", ["g", "grad_source", "grad_target"])
def test_user_function_that_raises_is_wrapped_and_chained(fname: str) -> None:
    err = rejects(lambda: user_scenario(**{fname: _raises}), "R2->R1", fname, "UserBug",
                  "division by the user's zero")
    assert isinstance(err, qf.ConstraintFunctionError)
    assert isinstance(err.__cause__, UserBug)
    assert (err.constraint, err.function) == ("R2->R1", fname)


@pytest.mark.parametrize("fname", ["grad_source", "grad_target"])
def test_gradient_of_wrong_shape(fname: str) -> None:
    rejects(lambda: user_scenario(**{fname: lambda a, b: np.zeros(3)}), "R2->R1", fname,
            "shape (3,)")


def test_g_that_returns_an_array() -> None:
    rejects(lambda: user_scenario(g=lambda a, b: np.zeros(2)), "R2->R1", "g(", "shape (2,)")


@pytest.mark.parametrize("fname,value", [("g", "0.5"), ("grad_target", "ab"),
                                         ("grad_source", {"x": 1.0}), ("g", None)],
                         ids=["g-str", "grad-str", "grad-dict", "g-None"])
def test_user_function_returning_a_wrong_type(fname: str, value: Any) -> None:
    err = rejects(lambda: user_scenario(**{fname: lambda a, b: value}), "R2->R1", fname,
                  kind=TypeError)
    assert isinstance(err, qf.ConstraintFunctionError) and isinstance(err, ValueError)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("fname", ["g", "grad_source", "grad_target"])
def test_user_function_returning_non_finite(fname: str, bad: float) -> None:
    value: Any = bad if fname == "g" else np.array([bad, 0.0])
    rejects(lambda: user_scenario(**{fname: lambda a, b: value}), "R2->R1", fname,
            "not finite")


def test_user_function_failing_mid_run_names_positions() -> None:
    """A gradient that breaks only away from the start is caught during the run."""
    def grad_t(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        if 0.05 < b[1] < 3.0:               # not at the start, nor at the set-points
            return np.array([np.nan, np.nan])
        return 2.0 * (b - a)
    s = user_scenario(grad_target=grad_t)
    rejects(lambda: qf.simulate(s, qf.ClosedFormSwitching()), "R2->R1", "grad_target",
            "q_target=")


def test_user_function_gets_copies_it_cannot_corrupt() -> None:
    def g(a: np.ndarray, b: np.ndarray) -> float:
        value = _g(a, b)
        a[:] = 1e9                           # a careless user writes into its arguments
        return value
    s = user_scenario(g=g)
    r = qf.simulate(s, qf.ClosedFormSwitching())
    assert np.abs(r.positions).max() < 10
