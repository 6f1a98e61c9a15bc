"""Text for a terminal (private): the one formatter of the command line's tables.

:func:`text_table` lays rows out in aligned columns no wider than a terminal: the
columns that do not fit go into further blocks, each repeating the first column.
"""

from __future__ import annotations

from collections.abc import Sequence

__all__ = ["WIDTH", "text_table"]

#: The widest line the command line prints [characters].
WIDTH = 100


def text_table(rows: Sequence[Sequence[str]], width: int = WIDTH, gap: int = 2,
               align: str | None = None) -> str:
    """Rows of cells as aligned text, each line at most ``width`` characters.

    Row 0 is the header, underlined with dashes; column 0 is left-aligned and the
    others right-aligned, unless ``align`` says otherwise. Columns that do not fit
    beside column 0 go into further blocks below, separated by a blank line, each
    starting with column 0 again. A cell wider than the room left is cut, ending in
    ``…``.

    Parameters
    ----------
    rows : sequence of sequence of str
        The header and the rows, all of one length.
    width : int
        The widest line [characters].
    gap : int
        Spaces between columns.
    align : str, optional
        ``"l"`` or ``"r"`` per column (default ``"lrr…"``).

    Examples
    --------
    >>> from qpformation._text import text_table
    >>> print(text_table([["metric", "a", "b"], ["max_g", "-0.1", "0.2"]], width=20))
    metric     a    b
    ------  ----  ---
    max_g   -0.1  0.2
    >>> print(text_table([["metric", "a", "b"], ["max_g", "-0.1", "0.2"]], width=12))
    metric     a
    ------  ----
    max_g   -0.1
    <BLANKLINE>
    metric    b
    ------  ---
    max_g   0.2
    """
    if not rows:
        return ""
    room = width - gap
    cells = [[str(c) for c in r] for r in rows]
    align = align or "l" + "r" * (len(cells[0]) - 1)
    natural = [max(len(r[i]) for r in cells) for i in range(len(cells[0]))]
    first = min(natural[0], max(room - max(natural[1:], default=0), room // 2))
    widths = [min(w, room - first) for w in natural[1:]]
    blocks: list[list[int]] = [[]]
    used = first
    for i, w in enumerate(widths, start=1):
        if blocks[-1] and used + gap + w > width:
            blocks.append([])
            used = first
        blocks[-1].append(i)
        used += gap + w
    out = []
    for block in blocks:
        cols = [(0, first)] + [(i, widths[i - 1]) for i in block]
        lines = []
        for k, r in enumerate(cells):
            lines.append((" " * gap).join(
                _fit(r[i], w).ljust(w) if align[i] == "l" else _fit(r[i], w).rjust(w)
                for i, w in cols).rstrip())
            if k == 0:
                lines.append((" " * gap).join("-" * w for _, w in cols))
        out.append("\n".join(lines))
    return "\n\n".join(out)


def _fit(cell: str, w: int) -> str:
    return cell if len(cell) <= w else cell[:max(w - 1, 0)] + "…"
