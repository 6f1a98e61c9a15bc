"""Random malformed experiment files: only named errors come out (hypothesis)."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qpformation as qf
from qpformation.experiment import SHIPPED_DIR, parse_experiment

TEXTS = {p.stem: p.read_text() for p in sorted(SHIPPED_DIR.glob("*.toml"))}
VALUES = ['-1', '0', '1e308', '-1e-300', 'nan', 'inf', '"inf"', '"x"', '""', 'true',
          '[]', '[1]', '[1, 2, 3]', '["a", 1]', '{}', '{ type = "nope" }', '3.5', '2',
          '"R99"', '[-5.0, 5.0]', '"closed-form"', '"qp-exact:nope"', '1e9']


@st.composite
def _mutated(draw):
    name = draw(st.sampled_from(sorted(TEXTS)))
    lines = TEXTS[name].splitlines()
    body = [i for i, ln in enumerate(lines) if ln.strip() and not ln.lstrip().startswith("#")]
    for _ in range(draw(st.integers(1, 3))):
        i = draw(st.sampled_from(body))
        what = draw(st.sampled_from(["value", "drop", "key", "junk"]))
        line = lines[i]
        if what == "value" and "=" in line:
            lines[i] = line.split("=", 1)[0] + "= " + draw(st.sampled_from(VALUES))
        elif what == "drop":
            lines[i] = ""
        elif what == "key" and "=" in line:
            lines[i] = "bogus_" + line.lstrip()
        else:
            lines[i] = line + draw(st.sampled_from([" ]", " = 1", "[[", " #"]))
    return name, "\n".join(lines)


@settings(max_examples=150, deadline=None)
@given(_mutated())
def test_only_named_errors(case):
    name, text = case
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qf.QPFormationWarning)
        try:
            exp = parse_experiment(text, source=f"{name}.toml")
        except qf.QPFormationError as exc:
            assert f"{name}.toml" in str(exc)
            assert "\n" not in str(exc)
            return
        for k in range(min(exp.instances, 2)):
            try:
                exp.scenario(k)
            except qf.QPFormationError:
                pass


# ------------------------------------------------------------------ found by a hostile sweep

TREE = """
[experiment]
name = "h"
[scenario]
builtin = "random_faulted_tree"
duration = 2.0
[sweep]
instances = 2
robots = [3, 6]
[[controllers]]
name = "closed-form"
"""


def _refused(text: str, *names: str, kind: type = qf.errors.ExperimentError) -> str:
    with pytest.raises(kind) as info:
        parse_experiment(text, source="h.toml")
    msg = str(info.value)
    for name in ("h.toml", *names):
        assert name in msg, f"{msg!r} does not name {name!r}"
    return msg


def test_experiment_name_with_a_line_break() -> None:
    _refused(TREE.replace('name = "h"', 'name = "a\\nb"'), "experiment.name", "printable")


def test_experiment_name_with_slashes_stays_one_folder_of_results() -> None:
    from qpformation.experiment.single import run_folder

    ex = parse_experiment(TREE.replace('name = "h"', 'name = "../../up"'))
    path = run_folder(ex, "closed-form", 1)
    assert path.parent == Path("results") and "/" not in path.name


def test_a_byte_order_mark_is_read_past(tmp_path: Path) -> None:
    from qpformation.experiment import load_experiment

    p = tmp_path / "bom.toml"
    p.write_text("\ufeff" + TREE, encoding="utf-8")
    assert load_experiment(p).name == "h"
    assert parse_experiment("\ufeff" + TREE).name == "h"


def test_fault_kinds_are_names() -> None:
    ex = parse_experiment(TREE.replace('duration = 2.0', 'duration = 2.0\nkinds = ["stop"]\n'
                                       'fault_count = [2, 2]'))
    assert {type(f).__name__ for f in ex.scenario(0).faults} == {"Stop"}
    _refused(TREE.replace('duration = 2.0', 'duration = 2.0\nkinds = "stop"'),
             "scenario.kinds", "array of names")


def test_fault_ranges_of_the_wrong_shape() -> None:
    _refused(TREE.replace('duration = 2.0', 'duration = 2.0\nfault_window = [1.0, 2.0, 3.0]'),
             "scenario.fault_window", "[low, high]")
    _refused(TREE.replace('duration = 2.0', 'duration = 2.0\nfault_count = [1.5, 2]'),
             "scenario.fault_count[0]", "expected an integer")


def test_fault_count_over_the_limit() -> None:
    _refused(TREE.replace('duration = 2.0', 'duration = 2.0\nfault_count = [1, 1000000000]'),
             "1,000,000,000 faults", "MAX_FAULTS")


def test_team_sizes_over_the_memory_budget() -> None:
    _refused(TREE.replace("robots = [3, 6]", "robots = [3, 1000000000]"), "robots",
             "MEMORY_BUDGET")


def test_shipped_monte_carlo_fault_counts_are_integers() -> None:
    from qpformation.experiment import load_experiment

    sc = load_experiment("montecarlo").scenario(0)
    assert 1 <= len(sc.faults) <= 3
