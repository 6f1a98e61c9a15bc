"""Hostile input at the one boundary: every kind answered with a named error, never accepted.

One test per kind, over a space of inputs where one fits (hypothesis): arrays that are
not real numbers of the documented shape; user functions (a filter's ``nominal``, an
environment's ``reward``, a constraint's ``g``, a controller, a sensor) that raise or
return anything else; numbers a float cannot hold or whose square overflows; ranges
given backwards; nesting and sizes beyond the limits; paths the system cannot name;
files that are not regular files.
"""

from __future__ import annotations

import io
import json
import os
import socket
import threading
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import qpformation as qf
from qpformation.controllers.base import ControlOutput
from qpformation.experiment import parse_experiment

warnings.simplefilter("ignore", qf.QPFormationWarning)
FAST = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])
LINE = qf.scenarios.paper_line(duration=0.5, stop_robot=None)
N = LINE.network.n

#: Values that are not real numbers: what a user may hand in or return by mistake.
NOT_NUMBERS = st.one_of(
    st.none(), st.text(max_size=5), st.booleans(), st.complex_numbers(allow_nan=False),
    st.builds(lambda s: np.full(s, "1"), st.sampled_from([(N, 2), (2,), ()])),
    st.builds(lambda s: np.ones(s, dtype=bool), st.sampled_from([(N, 2), (2,), ()])),
    st.builds(lambda s: np.ones(s, dtype=complex), st.sampled_from([(N, 2), (2,), ()])),
    st.builds(lambda: [[1.0, 2.0], [3.0]]), st.builds(object), st.dictionaries(
        st.text(max_size=2), st.floats(), max_size=2))
#: Real numbers of a shape other than (N, 2).
WRONG_SHAPES = st.sampled_from([(N,), (N, 3), (N - 1, 2), (N, 2, 2), (2 * N,), (0, 2)]).map(
    np.zeros)
NOT_FINITE = st.sampled_from([np.nan, np.inf, -np.inf]).flatmap(
    lambda bad: st.tuples(st.integers(0, N - 1), st.integers(0, 1)).map(
        lambda ij: _with(bad, ij)))


def _with(bad: float, ij: tuple[int, int]) -> np.ndarray:
    u = np.zeros((N, 2))
    u[ij] = bad
    return u


HOSTILE_COMMANDS = st.one_of(NOT_NUMBERS, WRONG_SHAPES, NOT_FINITE)
RAISES = st.sampled_from([ZeroDivisionError, KeyError, AttributeError, TypeError, ValueError,
                          RecursionError, OverflowError, IndexError])


# --------------------------------------------------------------------------- arrays in


@FAST
@given(HOSTILE_COMMANDS)
def test_formation_env_step_takes_real_finite_commands_of_its_shape_only(bad: Any) -> None:
    env = qf.FormationEnv(LINE)
    env.reset()
    with pytest.raises(qf.QPFormationError, match="FormationEnv.step"):
        env.step(bad)
    assert env.k == 0                                   # a refused step does not advance


@FAST
@given(NOT_NUMBERS)
def test_a_robot_command_by_name_must_be_two_real_numbers(bad: Any) -> None:
    env = qf.FormationEnv(LINE)
    env.reset()
    commands = {r: (0.0, 0.0) for r in LINE.robots}
    commands["R2"] = bad
    with pytest.raises(qf.QPFormationError, match="robot 'R2'"):
        env.step(commands)


@FAST
@given(st.one_of(st.integers(309, 2000).map(lambda k: 10**k),
                 st.floats(1.01e100, 1e308), st.floats(-1e308, -1.01e100)))
def test_a_length_whose_square_overflows_is_refused(big: Any) -> None:
    with pytest.raises(qf.InvalidInputError, match="radius"):
        qf.RangeConstraint("B", "A", abs(big) * 10 if isinstance(big, int) else abs(big),
                           1.0)
    with pytest.raises(qf.InvalidInputError, match=r"initial\['R1'\]|R1"):
        LINE.replace(initial={**{r: (0.0, -k * 1.0) for k, r in enumerate(LINE.robots)},
                              "R1": (big, 0.0)})


@FAST
@given(st.integers(309, 2000))
def test_an_integer_a_float_cannot_hold_is_named(digits: int) -> None:
    with pytest.raises(qf.InvalidInputError, match="a float can hold"):
        qf.Stop("R2", 10**digits, 1.0)
    text = parse_text(duration=str(10**digits))
    with pytest.raises(qf.QPFormationError, match="duration"):
        parse_experiment(text, source="x.toml").scenario(0)


@FAST
@given(st.floats(0, 100), st.floats(0.01, 100))
def test_a_range_given_backwards_is_refused(high: float, gap: float) -> None:
    with pytest.raises(qf.InvalidInputError, match="low <= high"):
        qf.scenarios.random_faulted_tree(5, fault_window=(high + gap, high))
    with pytest.raises(qf.InvalidInputError, match="low <= high"):
        qf.scenarios.random_faulted_tree(5, fault_duration=(high + gap, high))


# --------------------------------------------------------------------------- user functions


def _returning(value: Any) -> Any:
    if isinstance(value, type) and issubclass(value, BaseException):
        def fn(*_: Any) -> Any:
            raise value("from the user")
        return fn
    return lambda *_: value


USER_RESULTS = st.one_of(HOSTILE_COMMANDS, RAISES)


@FAST
@given(USER_RESULTS)
def test_a_filters_nominal_returns_real_finite_commands_or_is_named(value: Any) -> None:
    with pytest.raises(qf.errors.UserFunctionError, match="QPSafetyFilter.nominal"):
        qf.simulate(LINE, qf.QPSafetyFilter(nominal=_returning(value)))


@FAST
@given(st.one_of(NOT_NUMBERS.filter(lambda x: not isinstance(x, (int, float))
                                    or isinstance(x, bool)),
                 st.sampled_from([np.nan, np.inf, -np.inf, np.zeros(2), np.zeros((1, 2))]),
                 RAISES))
def test_a_gym_reward_returns_one_real_number_or_is_named(value: Any) -> None:
    env = qf.envs.FormationGymEnv(LINE, reward=_returning(value))
    env.reset(seed=0)
    with pytest.raises(qf.errors.UserFunctionError, match="reward"):
        env.step(env.action_space.sample())


@FAST
@given(st.one_of(NOT_NUMBERS.filter(lambda x: not isinstance(x, dict)),
                 st.sampled_from([np.zeros(N - 1), np.zeros((N, 2)), np.full(N, np.nan)]),
                 RAISES))
def test_a_pettingzoo_reward_returns_one_real_number_per_robot_or_is_named(value: Any) -> None:
    env = qf.envs.parallel_env(LINE, reward=_returning(value))
    env.reset(seed=0)
    with pytest.raises(qf.errors.UserFunctionError, match="reward"):
        env.step({a: np.zeros(2) for a in env.agents})


@FAST
@given(st.one_of(NOT_NUMBERS, st.sampled_from([np.zeros(3), np.nan, np.inf]), RAISES))
def test_a_constraint_function_returns_one_real_number_or_is_named(value: Any) -> None:
    c = qf.ConvexConstraint("R2", "R1", g=_returning(value), threshold=-0.5, name="user",
                            grad_source=lambda qs, qt: qs - qt,
                            grad_target=lambda qs, qt: qt - qs)
    with pytest.raises(qf.errors.ConstraintFunctionError, match="constraint R2->R1: g"):
        c.evaluate(np.zeros((1, 2)), np.ones((1, 2)))


class _Returns(qf.ClosedFormSwitching):
    """The paper's law, its output replaced field by field (a user's controller)."""

    def __init__(self, field: str, value: Any):
        super().__init__()
        self.field, self.value = field, value

    def compute(self, network: Any, views: Any, nominal: Any = None) -> Any:
        out = super().compute(network, views)
        if self.field == "whole":
            return self.value
        fields = {k: getattr(out, k) for k in ("u", "modes", "alpha", "g", "active")}
        fields[self.field] = self.value
        return ControlOutput(**fields)


@FAST
@given(st.one_of(
    st.tuples(st.just("whole"), st.one_of(st.none(), st.text(max_size=3), st.builds(dict))),
    st.tuples(st.just("u"), st.one_of(NOT_NUMBERS, WRONG_SHAPES)),
    st.tuples(st.just("modes"), st.one_of(
        st.integers(3, 127).map(lambda k: np.full(N, k, dtype=np.int8)),
        st.integers(-128, -1).map(lambda k: np.full(N, k, dtype=np.int8)),
        st.just(np.full(N, 0.5)), st.just(np.zeros(N + 1, dtype=np.int8)), NOT_NUMBERS)),
    st.tuples(st.sampled_from(["alpha", "g"]), st.one_of(NOT_NUMBERS, WRONG_SHAPES))))
def test_a_controllers_output_is_checked_where_the_simulator_takes_it(case: Any) -> None:
    field, value = case
    with pytest.raises(qf.QPFormationError, match="controller 'closed-form'"):
        qf.simulate(LINE, _Returns(field, value))


@FAST
@given(st.one_of(st.none(), st.text(max_size=3), st.integers(), st.builds(dict)))
def test_a_sensing_models_sensor_returns_views_or_is_named(value: Any) -> None:
    class Returns:
        def observe(self, t: float, q: Any) -> Any:
            return value

    class Model:
        def make(self, network: Any, dt: float, seed: int, faults: Any) -> Any:
            return Returns()

        def to_dict(self) -> dict[str, Any]:
            return {"kind": "user"}

    with pytest.raises(qf.errors.InvalidTypeError, match="Returns.observe returned"):
        qf.simulate(LINE.replace(sensing=Model()), qf.ClosedFormSwitching())


# --------------------------------------------------------------------------- nesting, sizes


def parse_text(duration: str = "1.0", extra: str = "") -> str:
    return (f'[experiment]\nname = "x"\n[scenario]\nbuiltin = "paper_line"\n'
            f"duration = {duration}\n{extra}\n[[controllers]]\nname = \"closed-form\"\n")


@settings(max_examples=15, deadline=None)
@given(st.integers(101, 20000))
def test_toml_nested_beyond_the_limit_is_refused(depth: int) -> None:
    text = parse_text(extra="headings = " + "[" * depth + "]" * depth)
    with pytest.raises(qf.errors.ExperimentError, match="MAX_NESTING"):
        parse_experiment(text, source="x.toml")


def _result(tmp_path: Path) -> Path:
    return qf.simulate(LINE, qf.ClosedFormSwitching()).save(tmp_path / "r.npz")


def _rewrite(path: Path, change: Any) -> None:
    """Rewrite a result file with ``change(members)`` applied to its arrays."""
    with np.load(path) as z:
        members = {k: z[k] for k in z.files}
    change(members)
    np.savez(path, **members)


@settings(max_examples=10, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(101, 200000))
def test_result_metadata_nested_beyond_the_limit_is_refused(tmp_path: Path, depth: int) -> None:
    path = _result(tmp_path)

    def nest(m: dict[str, Any]) -> None:
        doc = json.loads(m["__meta__"].tobytes())
        raw = json.dumps(doc)[:-1] + ', "deep": ' + "[" * depth + "]" * depth + "}"
        m["__meta__"] = np.frombuffer(raw.encode(), dtype=np.uint8)

    _rewrite(path, nest)
    with pytest.raises(qf.errors.ResultFileError, match="MAX_NESTING"):
        qf.SimResult.load(path)


def test_result_metadata_declared_beyond_its_limit_is_refused_before_it_is_read(
        tmp_path: Path) -> None:
    path = _result(tmp_path)
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "|u1", "fortran_order": False,
                                                  "shape": (3 * 2**29,)})   # 1.5 GiB
    with zipfile.ZipFile(path, "a") as zf, warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)            # a duplicate member name
        zf.writestr("__meta__.npy", header.getvalue() + b"{}")
    with pytest.raises(qf.errors.ResultFileError, match="MAX_METADATA_BYTES"):
        qf.SimResult.load(path)


@pytest.mark.parametrize("bad", [np.inf, -np.inf])
def test_an_alpha_that_is_infinite_is_refused(tmp_path: Path, bad: float) -> None:
    path = _result(tmp_path)

    def spoil(m: dict[str, Any]) -> None:
        m["alpha"] = m["alpha"].copy()
        m["alpha"][1, 1] = bad

    _rewrite(path, spoil)
    with pytest.raises(qf.errors.ResultFileError, match="'alpha' is infinite"):
        qf.SimResult.load(path)


@settings(max_examples=10, deadline=None)
@given(st.integers(10**6, 10**10))
def test_a_team_beyond_the_budget_is_refused_before_it_is_built(n: int) -> None:
    with pytest.raises(qf.errors.ResourceLimitError, match="paper_line"):
        qf.scenarios.paper_line(n=n)


@settings(max_examples=10, deadline=None)
@given(st.integers(10**5 + 1, 10**12))
def test_a_fault_count_beyond_the_limit_is_refused(count: int) -> None:
    text = (parse_text().replace('builtin = "paper_line"', 'builtin = "random_tree"')
            + f"[sweep]\ninstances = 2\n[sweep.faults]\ncount = {count}\n")
    with pytest.raises(qf.errors.ExperimentError, match="MAX_FAULTS"):
        parse_experiment(text, source="x.toml")


# --------------------------------------------------------------------------- paths, files


LONG_NAMES = st.integers(256, 600).map(lambda k: "n" * k)
NUL_NAMES = st.text(min_size=0, max_size=5).map(lambda s: f"a{s}\0b.npz")
TOO_LONG_PATHS = st.integers(2100, 3000).map(lambda k: "d/" * k + "r.npz")


@FAST
@given(st.one_of(LONG_NAMES, NUL_NAMES, TOO_LONG_PATHS))
def test_a_path_the_system_cannot_name_is_refused_everywhere(name: str) -> None:
    res = qf.SimResult.load.__self__  # the class: nothing is simulated for a path check
    with pytest.raises(qf.errors.ResultFileError, match="SimResult.load"):
        res.load(name)
    with pytest.raises(qf.errors.OutputFolderError, match="--out"):
        qf.experiment.compare("paper", name, progress=False)
    with pytest.raises(qf.errors.ExperimentError, match="experiment"):
        qf.experiment.load_experiment(name)


def test_save_refuses_a_path_the_system_cannot_name(tmp_path: Path) -> None:
    res = qf.simulate(LINE, qf.ClosedFormSwitching())
    for name in ("a\0b.npz", "n" * 300 + ".npz"):
        with pytest.raises(qf.errors.ResultFileError, match="SimResult.save"):
            res.save(tmp_path / name)


def _fifo(tmp_path: Path) -> str:
    os.mkfifo(tmp_path / "pipe")
    return str(tmp_path / "pipe")


def _socket(tmp_path: Path) -> str:
    s = socket.socket(socket.AF_UNIX)
    s.bind(str(tmp_path / "sock"))
    return str(tmp_path / "sock")


@pytest.mark.parametrize("make,what", [
    (_fifo, "a named pipe"), (lambda p: "/dev/zero", "a device"),
    (lambda p: "/dev/urandom", "a device"), (_socket, "a socket")],
    ids=["fifo", "dev-zero", "dev-urandom", "socket"])
def test_load_refuses_what_is_not_a_regular_file(tmp_path: Path, make: Any, what: str) -> None:
    """Each of these would hang or never end a read (a thread that hangs fails the test)."""
    path, outcome = make(tmp_path), []

    def load() -> None:
        try:
            qf.SimResult.load(path)
        except BaseException as exc:  # noqa: BLE001 - what it raised is checked below
            outcome.append(exc)

    reader = threading.Thread(target=load, daemon=True)
    reader.start()
    reader.join(60)                  # a hang, not a duration: the load reads nothing
    assert outcome, f"SimResult.load({path!r}) hangs"
    assert isinstance(outcome[0], qf.errors.ResultFileError), outcome
    assert f"is {what}, not a regular file" in str(outcome[0])
