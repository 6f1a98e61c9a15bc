"""The Examples of the public docstrings run, and every public class and function has one.

Every public name of the package and its layers (``__all__``; each object once) is
collected; each docstring's examples run as doctests, in a namespace of their own.
"""

from __future__ import annotations

import doctest
import importlib
import inspect
import warnings

import matplotlib
import pytest

import qpformation

matplotlib.use("Agg")

MODULES = ("qpformation", "qpformation.errors", "qpformation.model", "qpformation.model.library",
           "qpformation.laws", "qpformation.sim", "qpformation.qp", "qpformation.controllers",
           "qpformation.analysis.metrics", "qpformation.analysis.plot",
           "qpformation.analysis.frames", "qpformation.experiment", "qpformation.envs",
           "qpformation.ros", "qpformation.limits")
#: What the examples of a layer need beyond the core (its extra).
NEEDS = {"qpformation.envs.": ("gymnasium", "pettingzoo"), "qpformation.ros.": ("rosbags", "mcap")}


def public() -> dict[str, object]:
    """Every public class and function, each once, by its first public name."""
    out: dict[str, object] = {}
    seen: set[int] = set()
    for modname in MODULES:
        mod = importlib.import_module(modname)
        for name in mod.__all__:
            obj = getattr(mod, name)
            if (inspect.isclass(obj) or inspect.isfunction(obj)) and id(obj) not in seen:
                seen.add(id(obj))
                out[f"{modname}.{name}"] = obj
    return out


PUBLIC = public()
FINDER = doctest.DocTestFinder(recurse=False)


def examples_of(obj: object, name: str) -> list[doctest.DocTest]:
    doc = inspect.getdoc(obj) or ""
    return [t for t in FINDER.find(doc, name, globs={}) if t.examples] if doc else []


def test_every_name_of_the_front_has_examples():
    missing = [n for n in qpformation.__all__ if n != "__version__"
               and not examples_of(getattr(qpformation, n), n)]
    assert not missing, f"no Examples section: {missing}"


def test_every_public_class_and_function_has_examples():
    assert len(PUBLIC) > 150
    missing = [n for n, obj in PUBLIC.items() if not examples_of(obj, n)]
    assert not missing, f"no Examples section: {missing}"


WITH_EXAMPLES = [n for n, obj in PUBLIC.items() if examples_of(obj, n)]


@pytest.mark.parametrize("name", WITH_EXAMPLES)
def test_examples_run(name: str) -> None:
    for prefix, modules in NEEDS.items():
        if name.startswith(prefix):
            for module in modules:
                pytest.importorskip(module)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    said: list[str] = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", qpformation.QPFormationWarning)
        for test in examples_of(PUBLIC[name], name):
            runner.run(test, out=said.append)
    failed, attempted = runner.summarize(verbose=False)
    assert attempted and not failed, "".join(said)
