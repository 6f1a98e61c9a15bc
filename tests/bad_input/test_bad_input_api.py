"""Bad input through the Python API: user callables and parameters checked when used.

Each case raises a ``qf.QPFormationError`` that is also a ``ValueError`` (or a
``TypeError`` for a wrong type), with a message naming the culprit. One test per case.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

import qpformation as qf
from qpformation.controllers import control_step
from qpformation.sim.sensors import make_sensor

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
    assert isinstance(err, qf.errors.ConstraintFunctionError)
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
    assert isinstance(err, qf.errors.ConstraintFunctionError) and isinstance(err, ValueError)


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


# ------------------------------------------------------------------ parameters


@pytest.mark.parametrize("field,value", [("spacing", -1.0), ("spacing", 0.0),
                                         ("spacing", float("nan")), ("goal_distance", -1.0),
                                         ("jitter", -0.1)])
def test_random_tree_bad_length(field: str, value: float) -> None:
    rejects(lambda: qf.scenarios.random_tree(5, **{field: value}), "random_tree", field)


@pytest.mark.parametrize("seed", [-1, 1.5, True], ids=["negative", "float", "bool"])
def test_random_tree_bad_seed(seed: Any) -> None:
    rejects(lambda: qf.scenarios.random_tree(5, seed=seed), "random_tree", "seed")


def test_random_tree_numpy_integers_are_fine() -> None:
    s = qf.scenarios.random_tree(np.int64(4), seed=np.int64(3))
    assert s.robots == ("R0", "R1", "R2", "R3")


def test_faults_given_as_one_fault() -> None:
    rejects(lambda: scenario(faults=qf.Stop("R3", start=1.0, duration=2.0)),
            "Scenario.faults", "list", "faults=[Stop(", kind=TypeError)


@pytest.mark.parametrize("faults", ["R3", None, 3], ids=["str", "None", "int"])
def test_faults_not_a_list(faults: Any) -> None:
    rejects(lambda: scenario(faults=faults), "Scenario.faults", kind=TypeError)


def test_replace_unknown_field() -> None:
    rejects(lambda: scenario().replace(bogus=1), "Scenario.replace", "'bogus'", "'dt'",
            kind=TypeError)


def test_replace_network_is_not_a_field_to_set() -> None:
    rejects(lambda: scenario().replace(network=None), "'network'", kind=TypeError)


def test_scenario_name_not_a_string() -> None:
    rejects(lambda: scenario(name=None), "Scenario.name", kind=TypeError)


def test_headings_not_a_mapping() -> None:
    rejects(lambda: scenario(headings="north"), "Scenario.headings", kind=TypeError)


def test_fail_with_a_finite_duration() -> None:
    rejects(lambda: qf.Fail("R3", 1.0, duration=2), "Fail('R3')", "duration", "Stop('R3'")


def test_fail_for_good_accepts_duration_inf() -> None:
    assert qf.Fail("R3", 1.0, duration=float("inf")) == qf.Fail("R3", 1.0)


def test_fail_duration_of_wrong_type() -> None:
    rejects(lambda: qf.Fail("R3", 1.0, duration="2"), "Fail('R3').duration", kind=TypeError)


def test_control_step_mapping_missing_a_robot() -> None:
    rejects(lambda: control_step(scenario(), qf.ClosedFormSwitching(),
                                    {"R1": (0.0, 0.0), "R2": (0.0, -1.0)}), "positions", "'R3'")


def test_control_step_mapping_with_an_unknown_robot() -> None:
    rejects(lambda: control_step(scenario(), qf.ClosedFormSwitching(),
                                    {**START, "R9": (0.0, 0.0)}), "positions", "'R9'")


def test_control_step_mapping_in_another_order_is_fine() -> None:
    out = control_step(scenario(), qf.ClosedFormSwitching(),
                          {"R3": (0.0, -2.0), "R1": (0.0, 0.0), "R2": (0.0, -1.0)})
    assert out.u.shape == (3, 2)


@pytest.mark.parametrize("sensing", [qf.Sensing(noise_std=0.01), None],
                         ids=["noisy", "perfect"])
def test_simulate_negative_seed(sensing: Any) -> None:
    rejects(lambda: qf.simulate(scenario(sensing=sensing), qf.ClosedFormSwitching(), seed=-1),
            "seed", "-1")


@pytest.mark.parametrize("seed", [1.5, "1", True], ids=["float", "str", "bool"])
def test_simulate_seed_of_wrong_type(seed: Any) -> None:
    rejects(lambda: qf.simulate(scenario(sensing=qf.Sensing(noise_std=0.01)),
                                qf.ClosedFormSwitching(), seed=seed), "seed", kind=TypeError)


@pytest.mark.parametrize("make", [qf.scenarios.paper_line, qf.scenarios.paper_fig1,
                                  lambda **kw: qf.scenarios.random_tree(4, **kw)],
                         ids=["paper_line", "paper_fig1", "random_tree"])
def test_scenario_generator_unknown_keyword(make: Callable[..., Any]) -> None:
    rejects(lambda: make(bogus=1), "'bogus'", "unknown keyword", kind=TypeError)


def test_user_constraint_name_not_a_string() -> None:
    rejects(lambda: qf.ConvexConstraint("R1", "R2", g=_g, grad_source=_grad_s,
                                        grad_target=_grad_t, name=3), "R1->R2", "name",
            kind=TypeError)


def test_region_of_nan() -> None:
    rejects(lambda: qf.model.region(float("nan"), -1.0), "region", "NaN")


def test_formation_graph_h_with_strings() -> None:
    s = scenario()
    rejects(lambda: qf.model.formation_graph_h(s.formation, s.constraints, ["a", "b"]), "g",
            kind=TypeError)


def test_control_step_not_a_scenario() -> None:
    rejects(lambda: control_step("paper", qf.ClosedFormSwitching(),  # type: ignore[arg-type]
                                    np.zeros((3, 2))), "Scenario", kind=TypeError)


def test_summary_of_something_else() -> None:
    rejects(lambda: qf.metrics.summary("run.npz"), "SimResult",  # type: ignore[arg-type]
            kind=TypeError)


@pytest.mark.parametrize("tol", [-1.0, 0.0, float("nan")])
def test_summary_bad_goal_tolerance(tol: float) -> None:
    r = qf.simulate(scenario(), qf.ClosedFormSwitching())
    rejects(lambda: qf.metrics.summary(r, goal_tolerance=tol), "goal_tolerance")


def test_saturate_nonpositive_limit() -> None:
    rejects(lambda: qf.model.robots.saturate(np.ones((2, 2)), 0.0), "saturate", "max_speed")


@pytest.mark.parametrize("model", [qf.SingleIntegrator(), qf.Unicycle(), qf.CarLike()],
                         ids=["point", "unicycle", "car"])
def test_model_step_commands_of_wrong_shape(model: qf.model.RobotModel) -> None:
    state = model.initial_state(np.zeros((3, 2)), np.zeros(3))
    rejects(lambda: model.step(state, np.zeros((2, 2)), 0.05, np.ones(3)),
            f"{type(model).__name__}.step", "(3, 2)", "(2, 2)")


@pytest.mark.parametrize("model", [qf.SingleIntegrator(), qf.Unicycle()],
                         ids=["point", "unicycle"])
def test_model_step_nonpositive_dt(model: qf.model.RobotModel) -> None:
    state = model.initial_state(np.zeros((3, 2)), np.zeros(3))
    rejects(lambda: model.step(state, np.zeros((3, 2)), -1.0, np.ones(3)),
            f"{type(model).__name__}.step", "dt")


# ------------------------------------------------------------------ a Constraint subclass


class Wall(qf.Constraint):
    """A user subclass of Constraint: ``g = y_target − 10`` (stay below y = 10 m)."""

    result: Any = None

    @property
    def delta(self) -> float:
        return -0.5

    def evaluate(self, q_source: np.ndarray, q_target: np.ndarray) -> Any:
        if self.result is not None:
            return self.result
        k = len(q_target)
        return q_target[:, 1] - 10.0, np.zeros((k, 2)), np.tile([0.0, 1.0], (k, 1))


def wall_scenario(result: Any) -> qf.Scenario:
    wall = Wall("R2", "R1")
    object.__setattr__(wall, "result", result)
    return scenario(constraints=[wall, qf.RangeConstraint("R3", "R2")])


def test_constraint_subclass_written_correctly_runs() -> None:
    r = qf.simulate(wall_scenario(None), qf.ClosedFormSwitching())
    assert r.constraint_values[:, 0].max() < 0


@pytest.mark.parametrize("result", [(np.zeros(1), np.zeros(2)), "g",
                                    (np.zeros(1), np.zeros((1, 3)), np.zeros((1, 2)))],
                         ids=["two-arrays", "str", "wrong-shape"])
def test_constraint_subclass_returning_the_wrong_thing(result: Any) -> None:
    err = rejects(lambda: wall_scenario(result), "R2->R1", "Wall.evaluate")
    assert isinstance(err, qf.errors.ConstraintFunctionError) and err.function == "evaluate"


def test_constraint_subclass_returning_nan() -> None:
    rejects(lambda: wall_scenario((np.array([np.nan]), np.zeros((1, 2)), np.zeros((1, 2)))),
            "R2->R1", "Wall.evaluate", "not finite")


# ------------------------------------------------------------------ helpers given the wrong thing


@pytest.mark.parametrize("function", ["formation_errors", "mode_switches", "summary"])
def test_metrics_of_something_not_a_result(function: str) -> None:
    rejects(lambda: getattr(qf.metrics, function)("run.npz"), f"{function}()", "SimResult",
            kind=TypeError)


def test_alpha_bounds_without_a_scenario() -> None:
    r = qf.simulate(scenario(), qf.ClosedFormSwitching())
    rejects(lambda: qf.metrics.alpha_bounds(r, "paper"),  # type: ignore[arg-type]
            "alpha_bounds()", "Scenario", kind=TypeError)


def test_control_step_without_a_controller() -> None:
    rejects(lambda: control_step(scenario(), None, np.zeros((3, 2))),  # type: ignore[arg-type]
            "control_step()", "controller", kind=TypeError)


@pytest.mark.parametrize("sensing", [qf.PerfectSensing(), qf.Sensing(latency=0.1)],
                         ids=["perfect", "latency"])
def test_sensor_made_with_nonpositive_dt(sensing: Any) -> None:
    rejects(lambda: make_sensor(sensing, scenario().network, 0.0), "dt")


@pytest.mark.parametrize("lead", ["ab", (0.0, 1.0, 2.0)], ids=["str", "3-tuple"])
def test_setpoints_with_a_bad_lead_position(lead: Any) -> None:
    rejects(lambda: scenario().formation.setpoints(lead), "lead_position",
            kind=TypeError if isinstance(lead, str) else ValueError)


def test_leader_of_a_robot_not_in_the_graph() -> None:
    f = scenario().formation
    assert f.leader_of("R1") is None and f.leader_of("R3") == "R2"
    rejects(lambda: f.leader_of("R9"), "'R9'")


@pytest.mark.parametrize("method", ["constraint_values", "setpoints"])
def test_network_given_positions_of_wrong_shape(method: str) -> None:
    rejects(lambda: getattr(scenario().network, method)(np.zeros((2, 2))), "positions",
            "(3, 2)", "(2, 2)")


def test_integrate_arc_of_a_point_state() -> None:
    rejects(lambda: qf.model.cars.integrate_arc(np.zeros((3, 2)), np.zeros(3), np.zeros(3), 0.1,
                                              0.15), "integrate_arc", "(3, 2)")


def test_reference_velocity_of_mismatched_lengths() -> None:
    rejects(lambda: qf.model.cars.reference_velocity(np.zeros(3), np.zeros(2), np.zeros(3), 0.15),
            "reference_velocity", "(2,)")


# ------------------------------------------------------------------ constructor arguments

#: Every class of the public API a user builds (protocols, enums and namespaces aside).
BUILT = sorted(n for n in qf.__all__ if isinstance(getattr(qf, n), type)
               and not issubclass(getattr(qf, n), (BaseException, Warning, int))
               and not getattr(getattr(qf, n), "_is_protocol", False) and n != "Region")


def test_the_built_classes_are_found() -> None:
    assert {"Stop", "Slow", "Fail", "SensorDropout", "RangeConstraint", "Scenario",
            "QPSafetyFilter", "SimResult"} <= set(BUILT)


@pytest.mark.parametrize("name", BUILT)
def test_too_many_positional_arguments(name: str) -> None:
    cls = getattr(qf, name)
    err = rejects(lambda: cls(*range(40)), f"{name}()", "got 40", "positional", kind=TypeError)
    assert isinstance(err, qf.errors.InvalidTypeError)


@pytest.mark.parametrize("name", BUILT)
def test_unknown_keyword_argument(name: str) -> None:
    cls = getattr(qf, name)
    if any(p.kind is p.VAR_KEYWORD for p in inspect.signature(cls).parameters.values()):
        pytest.raises(qf.QPFormationError, cls, bogus_keyword=1)   # a named error all the same
        return
    rejects(lambda: cls(bogus_keyword=1), f"{name}()", "'bogus_keyword'", kind=TypeError)


def test_stop_with_five_positional_arguments() -> None:
    rejects(lambda: qf.Stop("R1", 1.0, 2.0, 3.0, 4.0), "Stop()",
            "at most 3 positional arguments (robot, start, duration), got 5", kind=TypeError)


def test_slow_with_a_misspelt_keyword() -> None:
    rejects(lambda: qf.Slow("R1", fator=0.5), "Slow()", "'fator'", "did you mean 'factor'",
            kind=TypeError)


def test_fail_with_duration_given_positionally() -> None:
    rejects(lambda: qf.Fail("R1", 1.0, 2.0), "Fail()", "(robot, at), got 3",
            "robot, at, start, duration", kind=TypeError)


def test_fault_without_a_robot() -> None:
    rejects(lambda: qf.Stop(), "Stop()", "missing the argument 'robot'", kind=TypeError)


def test_argument_given_twice() -> None:
    rejects(lambda: qf.Stop("R1", robot="R2"), "Stop()", "'robot' twice", kind=TypeError)


def test_subclass_of_a_public_class_is_named_by_its_own_name() -> None:
    class MyStop(qf.Stop):
        pass

    rejects(lambda: MyStop("R1", 1.0, 2.0, 3.0), "MyStop()", "got 4", kind=TypeError)


def test_a_type_error_inside_a_constructor_is_not_renamed() -> None:
    class Odd(qf.SingleIntegrator):
        def __post_init__(self) -> None:
            raise TypeError("my own bug")

    with pytest.raises(TypeError, match="my own bug") as info:
        Odd()
    assert not isinstance(info.value, qf.QPFormationError)


def test_signature_of_a_checked_class_is_its_own() -> None:
    assert list(inspect.signature(qf.Stop).parameters) == ["robot", "start", "duration"]


@pytest.mark.parametrize("call", ["simulate", "simulate_batch", "simulate_batch_iter"])
def test_function_called_with_too_many_arguments(call: str) -> None:
    rejects(lambda: getattr(qf, call)(*range(9)), f"{call}()", "got 9", kind=TypeError)


# ------------------------------------------------------------------ progress flags

@pytest.mark.parametrize("progress", ["yes", 1, None, "False"], ids=["yes", "1", "None", "False"])
def test_simulate_progress_not_a_bool(progress: Any) -> None:
    rejects(lambda: qf.simulate(scenario(), qf.ClosedFormSwitching(), progress=progress),
            "simulate: progress", repr(progress), kind=TypeError)


@pytest.mark.parametrize("call", ["simulate_batch", "simulate_batch_iter"])
def test_simulate_batch_progress_not_a_bool(call: str) -> None:
    rejects(lambda: list(getattr(qf, call)([scenario()], qf.ClosedFormSwitching(),
                                           progress="yes")),
            "simulate_batch: progress", "'yes'", kind=TypeError)


def test_numpy_bool_progress_is_fine() -> None:
    qf.simulate(scenario(), qf.ClosedFormSwitching(), progress=np.bool_(False))


@pytest.mark.parametrize("flag", ["progress", "figures", "report", "resume", "force"])
def test_compare_flag_not_a_bool(tmp_path: Any, flag: str) -> None:
    from qpformation.experiment.comparison import compare

    rejects(lambda: compare("paper", tmp_path / "out", **{flag: "yes"}), f"compare: {flag}",
            kind=TypeError)
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------ found by a hostile sweep

@pytest.mark.parametrize("experiment", [3, None, b"paper"], ids=["int", "None", "bytes"])
def test_compare_of_something_not_an_experiment(tmp_path: Any, experiment: Any) -> None:
    from qpformation.experiment.comparison import compare

    rejects(lambda: compare(experiment, tmp_path / "out"), "experiment", repr(experiment),
            kind=TypeError)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("out", [3, ""], ids=["int", "empty"])
def test_compare_into_something_not_a_folder(out: Any) -> None:
    from qpformation.experiment.comparison import compare

    rejects(lambda: compare("paper", out), "compare: out", repr(out), kind=TypeError)


def test_compare_with_more_jobs_than_the_machine_takes(tmp_path: Any) -> None:
    import os

    from qpformation.experiment.comparison import compare
    from qpformation.experiment.planning import JOBS_PER_CORE

    most = JOBS_PER_CORE * (os.cpu_count() or 1)
    rejects(lambda: compare("paper", tmp_path / "out", jobs=most + 1), f"jobs = {most + 1}",
            f"give at most {most}")
    assert not (tmp_path / "out").exists()


def test_load_experiment_of_an_empty_name() -> None:
    from qpformation.experiment import load_experiment

    rejects(lambda: load_experiment(""), "empty name", "paper")


def test_parse_experiment_of_bytes() -> None:
    from qpformation.experiment import parse_experiment

    rejects(lambda: parse_experiment(b"[experiment]", source="x.toml"),  # type: ignore[arg-type]
            "x.toml", "TOML text (str)", "bytes", kind=TypeError)


def test_check_scenario_of_something_else() -> None:
    rejects(lambda: qf.limits.check_scenario("x"), "check_scenario()",  # type: ignore[arg-type]
            "Scenario", "str", kind=TypeError)


@pytest.mark.parametrize("call", ["to_frame", "save", "load"])
def test_result_method_with_too_many_arguments(tmp_path: Any, call: str) -> None:
    r = qf.simulate(scenario(), qf.ClosedFormSwitching())
    rejects(lambda: getattr(r, call)(tmp_path / "a.npz", 2, 3), f"SimResult.{call}()",
            "positional argument", "got 3", kind=TypeError)


def test_env_step_with_too_many_arguments() -> None:
    env = qf.FormationEnv(scenario())
    env.reset()
    rejects(lambda: env.step(None, None), "FormationEnv.step()", "(commands), got 2",
            kind=TypeError)


def test_save_to_an_empty_path() -> None:
    r = qf.simulate(scenario(), qf.ClosedFormSwitching())
    rejects(lambda: r.save(""), "SimResult.save", "''", kind=TypeError)


@pytest.mark.parametrize("make", [qf.scenarios.random_tree, qf.scenarios.random_faulted_tree],
                         ids=["random_tree", "random_faulted_tree"])
def test_random_team_too_large_for_memory_is_refused_before_it_is_built(make: Any) -> None:
    err = rejects(lambda: make(10**9), make.__name__, "1000000000 robots", "MEMORY_BUDGET")
    assert isinstance(err, qf.errors.ResourceLimitError)


def test_random_faulted_tree_with_too_many_faults() -> None:
    err = rejects(lambda: qf.scenarios.random_faulted_tree(5, fault_count=(1, 10**9)),
                  "fault_count", "1,000,000,000", "MAX_FAULTS")
    assert isinstance(err, qf.errors.ResourceLimitError)


@pytest.mark.parametrize("field,value,says", [
    ("fault_count", "ab", "fault_count must be a pair"),
    ("fault_count", 3, "fault_count must be a pair"),
    ("fault_count", (1.5, 2), "fault_count must be a pair of integers"),
    ("fault_window", (0.0, "x"), "fault_window[1] must be a number"),
    ("fault_duration", (1.0, 2.0, 3.0), "fault_duration must be a pair")],
    ids=["str", "int", "floats", "window-str", "duration-3"])
def test_random_faulted_tree_ranges_of_the_wrong_kind(field: str, value: Any, says: str
                                                      ) -> None:
    rejects(lambda: qf.scenarios.random_faulted_tree(5, **{field: value}), says,
            kind=TypeError)
