"""The package's shape: layers that import one way, no circles, no private names across modules.

The layers, from the ground up (``docs/develop.md``): the base (version, errors, file
writes, input checks, the resource budget), ``model``, ``laws``, ``qp``,
``controllers``, ``sim``, ``analysis``, ``experiment``, ``envs``, ``bench``, ``ros``, the
command line, and the front (``qpformation/__init__.py``). A module imports only from
its own layer or the layers below; nothing below the front imports the front; no
module imports a name another module keeps private (a leading underscore); no function
imports a module of the package (an import placed inside a function to dodge a circle),
but for the wrappers of heavy packages (``qp/osqp_.py``, ``qp/cvxpy_.py``, … named with
a trailing underscore), which are loaded when first used;
and within a layer no two modules import each other, directly or around a circle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "qpformation"

BASE = ["_version", "_signals", "_warnings", "errors", "_io", "_text", "limits", "_validate"]
LAYERS = ["base", "model", "laws", "qp", "controllers", "sim", "analysis", "experiment", "envs",
          "bench", "ros", "cli", "front"]


def _module(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _layer(module: str) -> str:
    parts = module.split(".")
    if len(parts) == 1:
        return "front"
    head = parts[1]
    if head in BASE:
        return "base"
    if head in ("cli", "__main__"):
        return "cli"
    return head


def _imports(path: Path) -> list[tuple[ast.ImportFrom, str, bool]]:
    """Every ``from … import`` of the package in ``path``: (node, module, inside a function)."""
    tree = ast.parse(path.read_text())
    module = _module(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    inside: set[int] = set()
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            inside |= {id(n) for n in ast.walk(fn)}
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.ImportFrom):
            continue
        if node.level:
            base = package.split(".")
            if node.level > 1:
                base = base[:-(node.level - 1)]
            target = ".".join(base + ([node.module] if node.module else []))
        else:
            target = node.module or ""
        if target == "qpformation" or target.startswith("qpformation."):
            out.append((node, target, id(node) in inside))
    return out


def _resolved(node: ast.ImportFrom, target: str) -> list[str]:
    """The modules a ``from`` import loads (``from . import x`` loads ``pkg.x``)."""
    mods = []
    for alias in node.names:
        sub = ROOT.parent / Path(*f"{target}.{alias.name}".split("."))
        if sub.with_suffix(".py").exists() or (sub / "__init__.py").exists():
            mods.append(f"{target}.{alias.name}")
        else:
            mods.append(target)
    return mods


FILES = sorted(p for p in ROOT.rglob("*.py"))


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT.parent)))
def test_a_module_imports_only_its_own_layer_and_those_below(path: Path) -> None:
    here = _module(path)
    mine = LAYERS.index(_layer(here))
    for node, target, in_function in _imports(path):
        for dep in _resolved(node, target):
            if here == "qpformation" and in_function:
                continue                     # the front's lazy attributes
            if in_function and dep.rpartition(".")[2].endswith("_"):
                continue                     # a wrapper of a heavy package, loaded when used
            assert not in_function, f"{here} imports {dep} inside a function (line {node.lineno})"
            theirs = LAYERS.index(_layer(dep))
            assert theirs <= mine, f"{here} ({LAYERS[mine]}) imports {dep} ({LAYERS[theirs]})"
            if dep == "qpformation":
                assert here == "qpformation", f"{here} imports the package front"
            if _layer(dep) == "base" and _layer(here) == "base":
                a, b = here.split(".")[1], dep.split(".")[1]
                assert BASE.index(b) < BASE.index(a), f"{here} imports {dep}"


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT.parent)))
def test_no_module_imports_a_name_another_keeps_private(path: Path) -> None:
    for node, target, _ in _imports(path):
        for alias in node.names:
            name = alias.name
            if name.startswith("_") and not name.startswith("__"):
                sub = ROOT.parent / Path(*f"{target}.{name}".split("."))
                is_module = sub.with_suffix(".py").exists()
                assert is_module, f"{_module(path)} imports the private {target}.{name}"


def test_no_circles() -> None:
    graph: dict[str, set[str]] = {}
    for path in FILES:
        here = _module(path)
        deps = graph.setdefault(here, set())
        for node, target, in_function in _imports(path):
            if not in_function:
                deps.update(d for d in _resolved(node, target) if d != here)
    # packages' __init__ re-export their modules: an edge into a package is into its face
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in graph.get(m, ()):
            if d not in graph:
                continue
            if m.startswith(d + ".") or d.startswith(m + "."):
                continue                          # a package and its own modules
            if state.get(d) == 1:
                raise AssertionError("import circle: " + " -> ".join(stack[stack.index(d):] + [d]))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


@pytest.mark.parametrize("path", FILES, ids=lambda p: str(p.relative_to(ROOT.parent)))
def test_every_module_says_its_one_job_and_stays_short(path: Path) -> None:
    text = path.read_text()
    doc = ast.get_docstring(ast.parse(text))
    assert doc and doc.strip() and doc.strip() != "TODO", f"{path.name} has no docstring"
    assert len(text.splitlines()) <= 600, f"{path.name} has {len(text.splitlines())} lines"
