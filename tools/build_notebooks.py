"""Write ``notebooks/NN_name.ipynb`` from ``notebooks/src/NN_name.py``, executed, with outputs.

``python tools/build_notebooks.py [NN_name ...]`` (the ``notebooks`` extra installed):
each percent-format source is read by jupytext, run top to bottom by nbclient in
``notebooks/`` on the full horizons (``QPFORMATION_SHORT`` and ``MPLBACKEND`` unset, so
figures are drawn inline), and written next to ``notebooks/src`` with its outputs. Cell
ids are numbered, so an unchanged source gives the same cells; the folders of this
checkout are cut from the outputs. A cell that fails stops the build.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import jupytext
import nbclient
import nbformat

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
KERNEL = {"name": "python3", "display_name": "Python 3", "language": "python"}


def build(src: Path) -> nbformat.NotebookNode:
    """The notebook of one source, executed in ``notebooks/``."""
    nb = jupytext.read(src)
    nb.metadata = {"kernelspec": KERNEL}
    for k, cell in enumerate(nb.cells):
        cell.id, cell.metadata = f"{src.stem[:2]}-{k:02d}", {}
    env = {k: v for k, v in os.environ.items() if k not in ("QPFORMATION_SHORT", "MPLBACKEND")}
    nbclient.NotebookClient(nb, timeout=1200, kernel_name="python3", record_timing=False,
                            resources={"metadata": {"path": str(NOTEBOOKS)}}).execute(env=env)
    nb.metadata["language_info"] = {"name": "python"}
    text = nbformat.writes(nb).replace(str(NOTEBOOKS.parent) + os.sep, "")
    return nbformat.reads(text, as_version=4)


def main(names: list[str]) -> None:
    """Build every notebook, or those named."""
    sources = sorted((NOTEBOOKS / "src").glob("*.py"))
    unknown = sorted(set(names) - {src.stem for src in sources})
    if unknown:
        sys.exit("no source " + ", ".join(f"notebooks/src/{n}.py" for n in unknown))
    for src in sources:
        if names and src.stem not in names:
            continue
        start = time.perf_counter()
        nbformat.write(build(src), NOTEBOOKS / f"{src.stem}.ipynb")
        print(f"notebooks/{src.stem}.ipynb ({time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main(sys.argv[1:])
