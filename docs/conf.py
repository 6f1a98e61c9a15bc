"""Sphinx configuration of the qpformation documentation site.

Build it with ``python -m sphinx -W -b html docs docs/_build/html`` (the ``docs`` extra
installed). The API reference, the CLI reference and the experiment-file reference are
generated from the code by the directives of ``_ext/qpformation_docs.py``; the tutorials
are the committed notebooks of ``notebooks/``, rendered with their stored outputs.
"""

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

import qpformation  # noqa: E402

project = "qpformation"
author = "qpformation contributors"
copyright = "2026, qpformation contributors"
release = qpformation.__version__
version = release

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "myst_nb",
    "qpformation_docs",
]

# the notebooks are rendered with the outputs they were committed with: they are run in full
# by tools/build_notebooks.py, and tests/test_notebooks.py checks that each committed
# notebook is its source, run (building the site runs nothing)
nb_execution_mode = "off"
nb_merge_streams = True
myst_enable_extensions = ["dollarmath", "deflist", "colon_fence"]
myst_heading_anchors = 3
source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "_ext", "**/.ipynb_checkpoints"]
suppress_warnings = ["myst.header"]

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_format = "short"
autodoc_default_options = {"show-inheritance": False}
autodoc_class_signature = "separated"
autodoc_inherit_docstrings = True
napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_rtype = False
napoleon_preprocess_types = False
napoleon_use_param = True
napoleon_attr_annotations = True
napoleon_use_ivar = True

html_theme = "furo"
html_title = f"qpformation {release}"
html_static_path = ["_static"]
html_css_files = ["qpformation.css"]
