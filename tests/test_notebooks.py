"""The notebooks: each source runs top to bottom, and each committed notebook is its source, run.

A notebook's one source is ``notebooks/src/NN_name.py`` (percent format);
``python tools/build_notebooks.py`` writes ``notebooks/NN_name.ipynb`` from it with jupytext
and executes it, outputs and figures included. Here the sources run on short horizons
(``QPFORMATION_SHORT=1``), and every committed notebook must have its source's cells, run in
order, with outputs, an image wherever a cell draws a figure, and nothing of the machine it
was run on.
"""

import os
import re
from pathlib import Path

import jupytext
import nbclient
import nbformat
import pytest

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = ROOT / "notebooks"
SOURCES = sorted((NOTEBOOKS / "src").glob("*.py"))
DRAWS = re.compile(r"^fig\w* = qf\.plot\.", re.M)   # a top-level line that draws a figure
CHATTER = ("Polishing not needed",)                 # OSQP's, whatever its `verbose` says


def cells(nb):
    """A notebook's cells as (type, source) pairs."""
    return [(c.cell_type, c.source) for c in nb.cells]


def streams(nb, name):
    """The text a notebook's code cells wrote to ``name`` (stdout or stderr)."""
    return "".join(o.text for c in nb.cells if c.cell_type == "code" for o in c.outputs
                   if o.output_type == "stream" and o.name == name)


def test_every_source_has_its_notebook():
    assert len(SOURCES) >= 5
    assert [p.stem for p in SOURCES] == sorted(p.stem for p in NOTEBOOKS.glob("*.ipynb"))


@pytest.mark.parametrize("src", SOURCES, ids=lambda p: p.name)
def test_source_executes_on_short_horizons(src, tmp_path):
    nb = jupytext.read(src)
    env = {**os.environ, "QPFORMATION_SHORT": "1", "MPLBACKEND": "Agg"}
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(tmp_path)}})
    client.execute(env=env)
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs
              if o.output_type == "error"]
    assert not errors
    assert streams(nb, "stderr") == ""
    said = streams(nb, "stdout")
    assert not [w for w in CHATTER if w in said], f"{src.name} prints solver chatter"


@pytest.mark.parametrize("src", SOURCES, ids=lambda p: p.name)
def test_notebook_is_its_source_executed(src):
    path = NOTEBOOKS / f"{src.stem}.ipynb"
    remedy = f"run python tools/build_notebooks.py {src.stem}"
    nb = nbformat.read(path, as_version=4)
    assert cells(nb) == cells(jupytext.read(src)), f"{path.name} differs from {src.name}: {remedy}"
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1)), \
        f"{path.name} is not one run top to bottom: {remedy}"
    assert any(c.outputs for c in code), f"{path.name} has no outputs: {remedy}"
    if "qf.plot." in src.read_text():
        assert any("image/png" in o.get("data", {}) for c in code for o in c.outputs), \
            f"{path.name} draws figures but carries no image: {remedy}"
    for k, c in enumerate(code):
        kinds = [o.output_type for o in c.outputs]
        assert "error" not in kinds, f"{path.name}: code cell {k} failed"
        if DRAWS.search(c.source):
            assert any("image/png" in o.get("data", {}) for o in c.outputs), \
                f"{path.name}: code cell {k} draws a figure but carries no image: {remedy}"
    assert streams(nb, "stderr") == "", f"{path.name} writes to stderr"
    said = streams(nb, "stdout")
    assert not [w for w in CHATTER if w in said], f"{path.name} carries solver chatter"


@pytest.mark.parametrize("src", SOURCES, ids=lambda p: p.name)
def test_notebook_names_no_folder_of_the_machine_it_ran_on(src):
    text = (NOTEBOOKS / f"{src.stem}.ipynb").read_text()
    for folder in (str(ROOT), "site-packages"):
        assert folder not in text
