"""Sphinx directives that generate reference pages from the code that defines them.

- ``.. qpformation-api:: MODULE`` documents every name of ``MODULE.__all__``; a name that
  an earlier module of :data:`CANONICAL` already documents is linked to, not repeated.
- ``.. qpformation-cli::`` documents every command and option of
  :func:`qpformation.cli.build_parser`.
- ``.. qpformation-experiment-format::`` documents every table and key that the
  experiment checker accepts (:mod:`qpformation.experiment.checker`), the registries
  that the ``type`` and ``name`` keys look up, and the metrics of a run.

Each directive writes reStructuredText and parses it in place, so the pages hold no
generated file and cannot drift from the code.
"""

from __future__ import annotations

import argparse
import importlib
import inspect
import sys
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.pycode import ModuleAnalyzer
from sphinx.util.docutils import SphinxDirective

#: The modules whose public names the API reference documents, in the order that decides
#: where a name re-exported by several of them is documented (its first module here).
CANONICAL = (
    "qpformation.errors",
    "qpformation.model",
    "qpformation.model.library",
    "qpformation.laws",
    "qpformation.sim",
    "qpformation.qp",
    "qpformation.controllers",
    "qpformation.analysis.metrics",
    "qpformation.analysis.plot",
    "qpformation.analysis.animation",
    "qpformation.analysis.frames",
    "qpformation.analysis.drawing",
    "qpformation.experiment",
    "qpformation.envs",
    "qpformation.ros",
    "qpformation.limits",
    "qpformation",
)


def _public(modname: str) -> list[str]:
    mod = importlib.import_module(modname)
    return list(getattr(mod, "__all__", []))


def home(obj: Any, before: str) -> str | None:
    """The first module of :data:`CANONICAL` ahead of ``before`` that exports ``obj``."""
    if isinstance(obj, (bool, int, float, str)):
        return None                 # a number or a name: equal values are not one object
    for modname in CANONICAL:
        if modname == before:
            return None
        mod = importlib.import_module(modname)
        for name in _public(modname):
            if getattr(mod, name) is obj:
                return f"{modname}.{name}"
    return None


def attr_doc(obj: Any, name: str) -> list[str]:
    """The ``#:`` comment or the docstring under the assignment that defines ``name``."""
    for modname, mod in sorted(sys.modules.items()):
        if not modname.startswith("qpformation") or getattr(mod, name, None) is not obj:
            continue
        try:
            docs = ModuleAnalyzer.for_module(modname).find_attr_docs()
        except Exception:  # noqa: BLE001 - a module without source
            continue
        if ("", name) in docs:
            return [line for line in docs[("", name)] if line is not None]
    return []


def _summary(obj: Any) -> str:
    doc = inspect.getdoc(obj) or ""
    return doc.strip().split("\n\n")[0].replace("\n", " ")


class _RstDirective(SphinxDirective):
    """A directive whose content is reStructuredText it writes itself."""

    def lines(self) -> list[str]:  # pragma: no cover - overridden
        """The reStructuredText lines of the directive's content."""
        raise NotImplementedError

    def run(self) -> list[nodes.Node]:
        text = StringList()
        for line in self.lines():
            text.append(line, "<qpformation_docs>")
        container = nodes.container()
        self.state.nested_parse(text, self.content_offset, container, match_titles=True)
        return list(container.children)


class ApiDirective(_RstDirective):
    """``.. qpformation-api:: MODULE``: every public name of ``MODULE``."""

    required_arguments = 1

    def lines(self) -> list[str]:
        """An autodoc directive per name defined here, a link per name defined before."""
        modname = self.arguments[0]
        mod = importlib.import_module(modname)
        out = [f".. currentmodule:: {modname}", ""]
        linked = []
        for name in _public(modname):
            obj = getattr(mod, name)
            where = home(obj, modname)
            if where is not None:
                linked.append((name, where))
                continue
            if inspect.isclass(obj):
                out += [f".. autoclass:: {name}", "   :members:", ""]
            elif inspect.isfunction(obj) or inspect.isbuiltin(obj):
                out += [f".. autofunction:: {name}", ""]
            else:
                out += [f".. py:data:: {name}", ""]
                out += [f"   {line}" if line else "" for line in attr_doc(obj, name)]
                out += [""]
        if linked:
            out += ["Re-exported here, documented where they are defined:", ""]
            out += [f"- ``{modname}.{name}``: :obj:`{where}`" for name, where in linked]
            out += [""]
        return out


def _usage(parser: argparse.ArgumentParser) -> list[str]:
    usage = parser.format_usage().strip()
    return [".. code-block:: text", ""] + [f"   {line}" for line in usage.splitlines()] + [""]


def _options(parser: argparse.ArgumentParser) -> list[str]:
    out: list[str] = []
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        names = ", ".join(action.option_strings) or action.metavar or action.dest
        if action.option_strings and action.nargs != 0:
            names += f" {action.metavar or action.dest.upper()}"
        helptext = (action.help or "").replace("*", r"\*")
        if action.choices is not None and not isinstance(action, argparse._SubParsersAction):
            helptext += f" (one of: {', '.join(map(str, action.choices))})"
        out += [f"``{names}``", f"   {helptext}", ""]
    return out


class CliDirective(_RstDirective):
    """``.. qpformation-cli::``: the ``qpformation`` command and each of its commands."""

    def lines(self) -> list[str]:
        """The usage and options of the command, then of each subcommand."""
        from qpformation.cli import build_parser

        parser = build_parser()
        out = [parser.description or "", ""] + _usage(parser) + _options(parser)
        sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        helps = {c.dest: c.help for c in sub._choices_actions}
        for name, cmd in sub.choices.items():
            title = f"qpformation {name}"
            out += [title, "-" * len(title), ""]
            out += [(cmd.description or helps.get(name) or "").replace("*", r"\*"), ""]
            out += _usage(cmd) + _options(cmd)
        if parser.epilog:
            out += ["Exit status and more", "-" * 20, "", ".. code-block:: text", ""]
            out += [f"   {line}" for line in parser.epilog.strip().splitlines()] + [""]
        return out


def _params(cls: Any, skip: tuple[str, ...] = ()) -> str:
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):
        return ""
    names = [p for p in sig.parameters if p not in skip and p != "self"
             and sig.parameters[p].kind not in (inspect.Parameter.VAR_POSITIONAL,
                                                inspect.Parameter.VAR_KEYWORD)]
    return ", ".join(f"``{n}``" for n in names)


def _ref(obj: Any) -> str:
    where = home(obj, "")
    return f":class:`~{where}`" if where else f"``{getattr(obj, '__name__', obj)}``"


def _keys(title: str, keys: set[str] | frozenset[str] | tuple[str, ...], note: str) -> list[str]:
    return [f"``{title}``", f"   {note} Keys: " + ", ".join(f"``{k}``" for k in sorted(keys)), ""]


def _controller_class(factory: Any) -> Any:
    for arg in (None, "daqp"):
        try:
            return type(factory(arg, {}))
        except Exception:  # noqa: BLE001, S112 - a factory that needs its argument
            continue
    return None


class ExperimentFormatDirective(_RstDirective):
    """``.. qpformation-experiment-format::``: every table, key and registry."""

    def lines(self) -> list[str]:
        """Each table's keys, then each registry's entries and their parameters."""
        from qpformation.controllers import CONTROLLERS
        from qpformation.experiment import (
            BUILTIN_SCENARIOS,
            FAULTS,
            METRICS,
            ROBOT_MODELS,
            SENSING_MODELS,
        )
        from qpformation.experiment import checker as ck

        out = ["Tables and keys", "---------------", "",
               "Every key below is checked; any other key is refused with the nearest "
               "accepted one (\"did you mean\").", ""]
        out += _keys("(top level)", ck.TOP_KEYS, "The tables of an experiment file.")
        out += _keys("[experiment]", ck.EXPERIMENT_KEYS, "The experiment's name and seed.")
        out += _keys("[scenario]", ck.FULL_SCENARIO_KEYS,
                     "A scenario written out in full (``formation``, ``initial``, "
                     "``constraints``) or, with ``builtin = NAME``, a built-in scenario "
                     "taking its parameters as keys beside these:")
        out += _keys("[[controllers]]", ("name", "label", "instances"),
                     "One controller each; every other key is a keyword parameter of the "
                     "controller (below).")
        out += _keys("[sweep]", ck.SWEEP_KEYS, "Scenario instances drawn at random.")
        out += _keys("[sweep.world]", ck.SWEEP_WORLD_KEYS, "A random world of obstacles.")
        out += _keys("[sweep.faults]", ck.SWEEP_FAULT_KEYS, "Faults drawn per instance.")
        out += ["Built-in scenarios", "------------------", "",
                "``scenario.builtin`` names one of these; its parameters are keys of "
                "``[scenario]``.", ""]
        for name, fn in BUILTIN_SCENARIOS.items():
            out += [f"``{name}``", f"   {_summary(fn)} Parameters: {_params(fn) or 'none'}.",
                    ""]
        out += ["Controllers", "-----------", "",
                "``controllers[k].name`` names one of these (``qp-qpsolvers:SOLVER`` names "
                "the solver); the other keys of the table are keyword parameters of its "
                "class.", ""]
        for name, factory in CONTROLLERS.items():
            cls = _controller_class(factory)
            params = _params(cls, ("name", "backend")) if cls else ""
            out += [f"``{name}``", f"   {_ref(cls) if cls else ''}. Parameters: {params}.", ""]
        for title, registry, what, skip in (
                ("Robot models", ROBOT_MODELS, "``scenario.robot.type``", ()),
                ("Sensing models", SENSING_MODELS, "``scenario.sensing.type``", ()),
                ("Faults", FAULTS, "``scenario.faults[k].type`` and ``sweep.faults.type``",
                 ("robot",))):
            out += [title, "-" * len(title), "", f"{what} names one of these; the other "
                    "keys of its table are the class's parameters.", ""]
            for name, cls in registry.items():
                out += [f"``{name}``", f"   {_ref(cls)}. Parameters: "
                        f"{_params(cls, skip) or 'none'}.", ""]
        out += ["Metrics of a run", "----------------", "",
                "Each run's row in ``runs.csv`` has these columns.", "",
                ".. list-table::", "   :header-rows: 1", "", "   * - metric", "     - unit",
                "     - what it measures"]
        for name, m in METRICS.items():
            out += [f"   * - ``{name}``", f"     - {m.unit or '—'}",
                    f"     - {m.description}"]
        return out + [""]


def setup(app: Sphinx) -> dict[str, Any]:
    """Register the directives."""
    app.add_directive("qpformation-api", ApiDirective)
    app.add_directive("qpformation-cli", CliDirective)
    app.add_directive("qpformation-experiment-format", ExperimentFormatDirective)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
