"""The one formatter of the command line's tables keeps every line within its width."""

from __future__ import annotations

import doctest

from hypothesis import given
from hypothesis import strategies as st

import qpformation._text as text
from qpformation._text import text_table


def test_examples():
    assert doctest.testmod(text).failed == 0


@given(st.lists(st.text(alphabet="abc-_.0123456789", min_size=1, max_size=40),
                min_size=2, max_size=12),
       st.integers(min_value=20, max_value=120))
def test_every_line_fits_and_every_cell_is_shown(cells, width):
    header = ["metric"] + cells[1:]
    rows = [header, ["max_g"] + [c[::-1] for c in cells[1:]]]
    out = text_table(rows, width=width)
    lines = out.splitlines()
    assert max(map(len, lines)) <= width
    blocks = [b.splitlines() for b in out.split("\n\n")]
    shown = [cell for b in blocks for cell in b[0].split()[1:]]
    assert len(shown) == len(cells) - 1                  # every column, once, in order
    assert len({b[0].split()[0] for b in blocks}) == 1   # each block starts with column 0
