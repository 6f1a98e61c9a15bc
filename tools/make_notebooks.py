"""Write ``notebooks/*.ipynb`` from their sources in ``notebooks/src/*.py`` (outputs cleared).

The sources are in the percent format: a line ``# %%`` starts a code cell and
``# %% [markdown]`` a markdown cell whose lines are ``# ``-commented. Edit a source,
then run ``python tools/make_notebooks.py``; the test suite executes the notebooks
and checks that they match their sources and carry no outputs.
"""

from __future__ import annotations

import sys
from pathlib import Path

import nbformat
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook

ROOT = Path(__file__).resolve().parent.parent / "notebooks"


def cells_of(source: str) -> list:
    """The cells of a percent-format source."""
    cells = []
    kind, lines = None, []

    def flush() -> None:
        text = "\n".join(lines).strip("\n")
        if kind == "markdown":
            text = "\n".join(ln[2:] if ln.startswith("# ") else ln.lstrip("#")
                             for ln in text.splitlines())
            cells.append(new_markdown_cell(text))
        elif kind == "code":
            cells.append(new_code_cell(text))

    for line in source.splitlines():
        if line.startswith("# %%"):
            flush()
            kind, lines = ("markdown" if "[markdown]" in line else "code"), []
        else:
            lines.append(line)
    flush()
    return cells


def build(src: Path) -> nbformat.NotebookNode:
    """The notebook of one source file."""
    nb = new_notebook(cells=cells_of(src.read_text()))
    for k, cell in enumerate(nb.cells):
        cell["id"] = f"{src.stem[:2]}-{k:02d}"  # stable ids: regenerating changes nothing
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    nb.metadata["language_info"] = {"name": "python"}
    return nb


def main(argv: list[str]) -> None:
    """Write every notebook (or those named)."""
    for src in sorted((ROOT / "src").glob("*.py")):
        if argv and src.stem not in argv:
            continue
        nbformat.write(build(src), ROOT / f"{src.stem}.ipynb")
        print(f"wrote {ROOT / src.stem}.ipynb")


if __name__ == "__main__":
    main(sys.argv[1:])
