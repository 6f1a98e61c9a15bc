"""Random malformed experiment files: only named errors come out (hypothesis)."""

from __future__ import annotations

import warnings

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
