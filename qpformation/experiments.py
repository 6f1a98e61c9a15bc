"""Experiment files: TOML definitions of scenarios, controllers and sweeps.

An experiment file has four tables (every key is checked; an error names the file
and the key, e.g. ``experiments/x.toml: scenario.duration: must be > 0, got -1``)::

    [experiment]            # name, seed, description
    name = "paper"
    seed = 0

    [scenario]              # a built-in by name with keyword overrides ...
    builtin = "paper_line"
    duration = 45.0
    dt = 0.05
    robot = {type = "single-integrator", max_speed = 0.2}
    [[scenario.faults]]
    type = "stop"
    robot = "R3"
    start = 15.0
    duration = 7.0

    # ... or a full definition: [scenario.formation] (lead, goal, edges =
    # [[leader, follower, [dx, dy]], ...]), [scenario.initial] (robot = [x, y]),
    # [[scenario.constraints]] (type = "range", source, target, radius,
    # critical_radius), robot, faults, duration, dt, headings, sensing.

    [[controllers]]         # the controllers to compare, with their parameters
    name = "closed-form"
    gain = 1.0
    [[controllers]]
    name = "qp-osqp"
    label = "qp-osqp"       # optional: the run's label (default: the name)

    [sweep]                 # optional: many scenario instances
    instances = 200
    robots = [4, 20]        # random_tree only: team size drawn per instance
    perturb = 0.05          # uniform jitter of every initial position [m]
    [sweep.faults]          # random faults per instance
    type = "stop"           # any fault of qpformation.faults: stop, slow, fail, ...
    count = 1               # or [lo, hi]
    robots = "followers"    # "followers", "all" or a list of names
    start = [5.0, 30.0]     # uniform [s]
    duration = [2.0, 10.0]  # uniform [s]; "inf" for good

Faults (``[[scenario.faults]]``) name a class of :mod:`qpformation.faults` by
``type`` (``stop``, ``slow``, ``fail``, ``sensor-dropout``) and give its keywords
(``robot``, ``start``, ``duration``, ``factor``; ``fail`` takes ``at``); a
``duration`` of ``"inf"`` (the default) lasts for good.

Model types map to constructor keywords by type name: ``robot = {type = "car",
...}`` builds the class of :mod:`qpformation.dynamics` whose name matches (``car``,
``CarLike``, ``single-integrator``, ``SingleIntegrator`` ...) with the remaining
keys as keywords; ``[scenario.sensing]`` does the same with
:mod:`qpformation.sensing` (``type = "perfect"`` → ``PerfectSensing``).

Every scenario instance ``k`` gets its own seed, derived from the experiment's
seed alone (:func:`instance_seed`), so any single run can be re-run by itself.
"""

from __future__ import annotations

import difflib
import hashlib
import inspect
import json
import math
import os
import re
import sys
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import dynamics, scenarios, sensing
from . import faults as faults_module
from .constraints import Constraint, RangeConstraint
from .controllers.base import Controller
from .controllers.registry import make_controller
from .errors import ExperimentError, QPFormationError, QPFormationWarning
from .faults import Fail, Fault
from .graphs import ConstraintGraph, FormationGraph
from .scenario import Scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10: the same parser, as a package
    import tomli as tomllib

__all__ = [
    "BUILTIN_SCENARIOS",
    "SHIPPED_DIR",
    "ControllerSpec",
    "Experiment",
    "experiment_path",
    "instance_seed",
    "load_experiment",
    "parse_experiment",
    "shipped_experiments",
]

BUILTIN_SCENARIOS: dict[str, Callable[..., Scenario]] = {
    "paper_line": scenarios.paper_line,
    "paper_fig1": scenarios.paper_fig1,
    "random_tree": scenarios.random_tree,
}
"""Built-in scenarios by experiment name (keyword overrides go to these functions)."""

_TOP_KEYS = {"experiment", "scenario", "controllers", "sweep"}
_EXPERIMENT_KEYS = {"name", "seed", "description"}
_COMMON_SCENARIO_KEYS = {"name", "duration", "dt", "robot", "faults", "sensing", "headings"}
_FULL_SCENARIO_KEYS = _COMMON_SCENARIO_KEYS | {"formation", "initial", "constraints"}
_SWEEP_KEYS = {"instances", "robots", "perturb", "faults"}
_SWEEP_FAULT_KEYS = {"type", "count", "robots", "start", "duration", "factor"}
_SENSING_ALIASES = {"noisy": ("Sensing",), "imperfect": ("Sensing",)}
_MODEL_ALIASES = {"car": ("CarLike", "Car", "CarLikeRobot", "Bicycle"),
                  "unicycle": ("Unicycle", "UnicycleRobot"),
                  "single": ("SingleIntegrator",), "point": ("SingleIntegrator",),
                  "holonomic": ("SingleIntegrator",)}


# --------------------------------------------------------------------------- checks

class _Checker:
    """Raises :class:`ExperimentError` naming the file and the key."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, key: str, message: str) -> ExperimentError:
        where = f"{self.source}: {key}: " if key else f"{self.source}: "
        return ExperimentError(where + message)

    def table(self, value: Any, key: str) -> dict[str, Any]:
        if not isinstance(value, Mapping):
            raise self.fail(key, f"expected a table, got {_show(value)}")
        return dict(value)

    def keys(self, table: Mapping[str, Any], allowed: set[str], key: str) -> None:
        for k in table:
            if k not in allowed:
                raise self.fail(_join(key, k), f"unknown key; expected one of {sorted(allowed)}")

    def required(self, table: Mapping[str, Any], k: str, key: str) -> Any:
        if k not in table:
            raise self.fail(_join(key, k), "missing key")
        return table[k]

    def number(self, value: Any, key: str, *, positive: bool = False,
               nonnegative: bool = False, allow_inf: bool = False) -> float:
        if allow_inf and isinstance(value, str) and value.lower() in ("inf", "infinity"):
            return math.inf
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"expected a number, got {_show(value)}")
        x = float(value)
        if math.isnan(x) or (math.isinf(x) and not allow_inf):
            raise self.fail(key, f"expected a finite number, got {x}")
        if positive and not x > 0:
            raise self.fail(key, f"must be > 0, got {value}")
        if nonnegative and not x >= 0:
            raise self.fail(key, f"must be >= 0, got {value}")
        return x

    def integer(self, value: Any, key: str, *, minimum: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"expected an integer, got {_show(value)}")
        if minimum is not None and value < minimum:
            raise self.fail(key, f"must be >= {minimum}, got {value}")
        return value

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"expected a non-empty string, got {_show(value)}")
        return value

    def point(self, value: Any, key: str) -> tuple[float, float]:
        if not isinstance(value, list) or len(value) != 2:
            raise self.fail(key, f"expected a point [x, y], got {_show(value)}")
        return (self.number(value[0], f"{key}[0]"), self.number(value[1], f"{key}[1]"))

    def interval(self, value: Any, key: str, *, positive: bool = False,
                 nonnegative: bool = False, allow_inf: bool = False) -> tuple[float, float]:
        """A number ``x`` (the interval ``[x, x]``) or ``[lo, hi]``."""
        if isinstance(value, list):
            if len(value) != 2:
                raise self.fail(key, f"expected a number or [low, high], got {_show(value)}")
            lo = self.number(value[0], f"{key}[0]", positive=positive,
                             nonnegative=nonnegative, allow_inf=allow_inf)
            hi = self.number(value[1], f"{key}[1]", positive=positive,
                             nonnegative=nonnegative, allow_inf=allow_inf)
            if hi < lo:
                raise self.fail(key, f"expected low <= high, got {value}")
            return (lo, hi)
        x = self.number(value, key, positive=positive, nonnegative=nonnegative,
                        allow_inf=allow_inf)
        return (x, x)

    def int_interval(self, value: Any, key: str, minimum: int) -> tuple[int, int]:
        if isinstance(value, list):
            if len(value) != 2:
                raise self.fail(key, f"expected an integer or [low, high], got {_show(value)}")
            lo = self.integer(value[0], f"{key}[0]", minimum=minimum)
            hi = self.integer(value[1], f"{key}[1]", minimum=minimum)
            if hi < lo:
                raise self.fail(key, f"expected low <= high, got {value}")
            return (lo, hi)
        x = self.integer(value, key, minimum=minimum)
        return (x, x)


def _show(value: Any) -> str:
    kind = {bool: "boolean", int: "integer", float: "number", str: "string", list: "array",
            dict: "table"}.get(type(value), type(value).__name__)
    return f"{kind} {value!r}"


def _join(key: str, k: str | int) -> str:
    if isinstance(k, int):
        return f"{key}[{k}]"
    return f"{key}.{k}" if key else k


def _norm(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


def _resolve_type(module: Any, type_name: str, suffix: str,
                  aliases: Mapping[str, Sequence[str]]) -> type | None:
    """The class of ``module.__all__`` that ``type_name`` names (case, ``-`` and ``_`` free)."""
    names = [n for n in getattr(module, "__all__", ()) if isinstance(getattr(module, n, None),
                                                                     type)]
    want = _norm(type_name)
    for n in names:
        if _norm(n) in (want, want + _norm(suffix)):
            return getattr(module, n)  # type: ignore[no-any-return]
    for alias in aliases.get(want, ()):
        if alias in names:
            return getattr(module, alias)  # type: ignore[no-any-return]
    return None


def _known_types(module: Any) -> list[str]:
    return sorted(n for n in getattr(module, "__all__", ())
                  if isinstance(getattr(module, n, None), type)
                  and not getattr(getattr(module, n), "_is_protocol", False))


# --------------------------------------------------------------------------- specs

@dataclass(frozen=True)
class ControllerSpec:
    """One controller of an experiment.

    Attributes
    ----------
    label : str
        The run's label in tables and file names (unique in the experiment).
    name : str
        The controller's experiment name (``closed-form``, ``qp-osqp``, ...).
    params : dict
        Keyword parameters of the controller.
    """

    label: str
    name: str
    params: dict[str, Any] = field(default_factory=dict)

    def make(self) -> Controller:
        """A fresh controller."""
        return make_controller(self.name, **self.params)


@dataclass(frozen=True)
class _SweepFaults:
    kind: str
    count: tuple[int, int]
    robots: str | tuple[str, ...]
    start: tuple[float, float]
    duration: tuple[float, float]
    factor: tuple[float, float]


@dataclass(frozen=True)
class _Sweep:
    instances: int = 1
    robots: tuple[int, int] | None = None
    perturb: float = 0.0
    faults: _SweepFaults | None = None


def instance_seed(seed: int, instance: int) -> int:
    """The seed of scenario instance ``instance`` of an experiment with seed ``seed``.

    It is the first word of ``numpy.random.SeedSequence(seed, spawn_key=(instance,))``
    (the ``instance``-th child of ``SeedSequence(seed).spawn``), so it depends on
    nothing but the two integers.
    """
    ss = np.random.SeedSequence(seed, spawn_key=(instance,))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


@dataclass(frozen=True)
class Experiment:
    """A validated experiment file: a scenario recipe, controllers and a sweep.

    Build one with :func:`load_experiment` or :func:`parse_experiment`. It holds
    only plain data (it pickles to worker processes and Dask workers).

    Attributes
    ----------
    name : str
        The experiment's name (``[experiment] name``, default the file's stem).
    seed : int
        The experiment's seed; instance seeds derive from it (:func:`instance_seed`).
    description : str
    controllers : tuple of ControllerSpec
    instances : int
        Number of scenario instances (1 without a sweep).
    source : str
        Where it was read from (used in messages).
    data : dict
        The parsed TOML document.
    """

    name: str
    seed: int
    description: str
    controllers: tuple[ControllerSpec, ...]
    source: str
    data: dict[str, Any]
    _sweep: _Sweep = field(repr=False)

    @property
    def instances(self) -> int:
        """Number of scenario instances."""
        return self._sweep.instances

    @property
    def is_sweep(self) -> bool:
        """Whether the experiment has more than one scenario instance."""
        return self._sweep.instances > 1

    @property
    def text(self) -> str:
        """The file's text (as parsed), for reports."""
        return str(self.data.get("__text__", ""))

    def fingerprint(self) -> str:
        """A hash of the definition (resuming into a folder checks it)."""
        doc = {k: v for k, v in self.data.items() if k != "__text__"}
        blob = json.dumps(doc, sort_keys=True, default=str).encode()
        return hashlib.sha256(blob).hexdigest()[:16]

    def controller(self, label: str) -> ControllerSpec:
        """The controller spec labelled ``label``."""
        for c in self.controllers:
            if c.label == label:
                return c
        raise ExperimentError(f"{self.source}: no controller {label!r} in the experiment; "
                              f"controllers are {[c.label for c in self.controllers]}")

    def seed_of(self, instance: int) -> int:
        """The seed of scenario instance ``instance``."""
        self._check_instance(instance)
        return instance_seed(self.seed, instance)

    def _check_instance(self, instance: int) -> None:
        if isinstance(instance, bool) or not isinstance(instance, (int, np.integer)) \
                or not 0 <= instance < self.instances:
            raise ExperimentError(f"{self.source}: instance must be an integer in "
                                  f"[0, {self.instances - 1}], got {instance!r}")

    def scenario(self, instance: int = 0) -> Scenario:
        """Scenario instance ``instance`` (deterministic in the experiment's seed).

        Warnings of the scenario's checks (an unsafe start after perturbation) are
        not shown; :meth:`scenario_warnings` lists them.
        """
        return self._build(instance)[0]

    def scenario_warnings(self, instance: int = 0) -> list[str]:
        """Messages of the warnings that building instance ``instance`` raised."""
        return self._build(instance)[1]

    def _build(self, instance: int) -> tuple[Scenario, list[str]]:
        self._check_instance(instance)
        ck = _Checker(self.source)
        seed = instance_seed(self.seed, instance)
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        sw = self._sweep
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", QPFormationWarning)
            scen = _build_scenario(ck, self.data["scenario"], sw, rng, seed, instance)
        msgs = [str(w.message) for w in caught if issubclass(w.category, QPFormationWarning)]
        return scen, msgs


# --------------------------------------------------------------------------- parsing

SHIPPED_DIR = Path(__file__).resolve().parent / "experiment" / "data"
"""The folder of the experiment files that ship with the package."""


def shipped_experiments() -> dict[str, Path]:
    """The experiment files shipped with the package, by name (the file's stem)."""
    return {p.stem: p for p in sorted(SHIPPED_DIR.glob("*.toml"))}


def experiment_path(target: str | Path) -> Path:
    """The TOML file that ``target`` names.

    Parameters
    ----------
    target : str or Path
        A path to a TOML file, or the name of a shipped experiment (``"paper"``,
        ``"fig1"``, ...: :func:`shipped_experiments`). A path that does not exist,
        whose folder is named ``experiments`` and whose stem names a shipped
        experiment (``experiments/paper.toml``, as in a checkout of the repository)
        reads the shipped file.

    Raises
    ------
    ExperimentError
        ``target`` is neither a file nor a shipped name; the message lists the
        shipped names, and the nearest one when it looks like a typo.
    """
    path = Path(target)
    if path.exists():
        return path
    shipped = shipped_experiments()
    text = str(target)
    if text in shipped:
        return shipped[text]
    if path.suffix == ".toml" and path.parent.name == "experiments" and path.stem in shipped:
        return shipped[path.stem]
    if path.suffix != ".toml" and "/" not in text and os.sep not in text:
        near = difflib.get_close_matches(text, list(shipped), n=1)
        hint = f"did you mean {near[0]!r}? " if near else ""
        raise ExperimentError(f"unknown experiment {text!r}; {hint}shipped: {sorted(shipped)} "
                              "(or give a TOML file)")
    return path


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment file, or a shipped experiment by name.

    Parameters
    ----------
    path : str or Path
        A TOML file, or a shipped experiment's name (:func:`experiment_path`).

    Raises
    ------
    ExperimentError
        The file is missing, is not TOML, or a key is missing, unknown, of the wrong
        type or out of range; the message names the file and the key.
    """
    path = experiment_path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ExperimentError(f"{path}: cannot read the experiment file ({exc.strerror})"
                              ) from None
    except UnicodeDecodeError:
        raise ExperimentError(f"{path}: not a TOML file (not UTF-8 text)") from None
    return parse_experiment(text, source=str(path), default_name=path.stem)


def parse_experiment(text: str, source: str = "<experiment>",
                     default_name: str = "experiment") -> Experiment:
    """Validate an experiment given as TOML text (see :func:`load_experiment`)."""
    ck = _Checker(source)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ExperimentError(f"{source}: not a TOML file ({exc})") from None
    ck.keys(doc, _TOP_KEYS, "")
    exp = ck.table(doc.get("experiment", {}), "experiment")
    ck.keys(exp, _EXPERIMENT_KEYS, "experiment")
    name = ck.string(exp.get("name", default_name), "experiment.name")
    seed = ck.integer(exp.get("seed", 0), "experiment.seed", minimum=0)
    description = exp.get("description", "")
    if not isinstance(description, str):
        raise ck.fail("experiment.description", f"expected a string, got {_show(description)}")
    scen = ck.table(ck.required(doc, "scenario", ""), "scenario")
    controllers = _parse_controllers(ck, ck.required(doc, "controllers", ""))
    sweep = _parse_sweep(ck, doc.get("sweep"), scen)
    data = dict(doc)
    data["__text__"] = text
    ex = Experiment(name=name, seed=seed, description=description, controllers=controllers,
                    source=source, data=data, _sweep=sweep)
    # build instance 0 once so every scenario error shows at load time
    ex.scenario(0)
    return ex


def _parse_controllers(ck: _Checker, value: Any) -> tuple[ControllerSpec, ...]:
    if not isinstance(value, list) or not value:
        raise ck.fail("controllers", f"expected a non-empty array of tables or names, "
                                     f"got {_show(value)}")
    specs: list[ControllerSpec] = []
    for k, item in enumerate(value):
        key = f"controllers[{k}]"
        if isinstance(item, str):
            item = {"name": item}
        tab = ck.table(item, key)
        name = ck.string(ck.required(tab, "name", key), f"{key}.name")
        label = ck.string(tab.get("label", name), f"{key}.label")
        if not re.fullmatch(r"[A-Za-z0-9_.:+-]+", label):
            raise ck.fail(f"{key}.label", f"only letters, digits and _.:+- are allowed, "
                                          f"got {label!r}")
        params = {p: val for p, val in tab.items() if p not in ("name", "label")}
        try:
            make_controller(name, **params)
        except QPFormationError as exc:
            raise ck.fail(f"{key}.name", str(exc)) from None
        except (TypeError, ValueError) as exc:
            raise ck.fail(key, f"controller {name!r}: {exc}") from None
        if any(s.label == label for s in specs):
            raise ck.fail(f"{key}.label", f"duplicate controller label {label!r}; give each "
                                          "controller a distinct label")
        specs.append(ControllerSpec(label, name, params))
    return tuple(specs)


def _parse_sweep(ck: _Checker, value: Any, scen: Mapping[str, Any]) -> _Sweep:
    if value is None:
        return _Sweep()
    tab = ck.table(value, "sweep")
    ck.keys(tab, _SWEEP_KEYS, "sweep")
    instances = ck.integer(tab.get("instances", 1), "sweep.instances", minimum=1)
    robots = None
    if "robots" in tab:
        if scen.get("builtin") != "random_tree":
            raise ck.fail("sweep.robots", "a team-size range needs scenario.builtin = "
                                          "\"random_tree\"")
        if "n" in scen:
            raise ck.fail("scenario.n", "give either scenario.n or sweep.robots, not both")
        robots = ck.int_interval(tab["robots"], "sweep.robots", minimum=1)
    perturb = ck.number(tab.get("perturb", 0.0), "sweep.perturb", nonnegative=True)
    faults = None
    if "faults" in tab:
        ft = ck.table(tab["faults"], "sweep.faults")
        ck.keys(ft, _SWEEP_FAULT_KEYS, "sweep.faults")
        kind = _fault_class(ck, ft.get("type", "stop"), "sweep.faults.type").__name__
        count = ck.int_interval(ft.get("count", 1), "sweep.faults.count", minimum=0)
        who = ft.get("robots", "followers")
        rob: str | tuple[str, ...]
        if isinstance(who, str):
            if who not in ("followers", "all"):
                raise ck.fail("sweep.faults.robots", f"expected \"followers\", \"all\" or a "
                                                     f"list of robot names, got {who!r}")
            rob = who
        elif isinstance(who, list) and who:
            rob = tuple(ck.string(r, f"sweep.faults.robots[{i}]") for i, r in enumerate(who))
        else:
            raise ck.fail("sweep.faults.robots", f"expected \"followers\", \"all\" or a list "
                                                 f"of robot names, got {_show(who)}")
        start = ck.interval(ck.required(ft, "start", "sweep.faults"), "sweep.faults.start",
                            nonnegative=True)
        dur = ck.interval(ft.get("duration", "inf"), "sweep.faults.duration", positive=True,
                          allow_inf=True)
        if math.isinf(dur[1]) and dur[0] != dur[1]:
            raise ck.fail("sweep.faults.duration", "a range cannot end at \"inf\"; give "
                                                   "\"inf\" alone for faults for good")
        factor = ck.interval(ft.get("factor", 0.5), "sweep.faults.factor", nonnegative=True)
        if factor[1] > 1:
            raise ck.fail("sweep.faults.factor", f"must be in [0, 1], got {ft.get('factor')}")
        if "factor" in ft and kind != "Slow":
            raise ck.fail("sweep.faults.factor", "only a \"slow\" fault takes a factor")
        faults = _SweepFaults(kind, count, rob, start, dur, factor)
    return _Sweep(instances, robots, perturb, faults)


# --------------------------------------------------------------------------- building

def _build_model(ck: _Checker, value: Any, key: str, module: Any, suffix: str,
                 aliases: Mapping[str, Sequence[str]], role: str) -> Any:
    """A model object from ``{type = NAME, keyword = value, ...}``."""
    tab = ck.table(value, key)
    type_name = ck.string(ck.required(tab, "type", key), f"{key}.type")
    cls = _resolve_type(module, type_name, suffix, aliases)
    if cls is None:
        raise ck.fail(f"{key}.type", f"unknown {role} {type_name!r}; known: "
                                     f"{_known_types(module)}")
    params = {k: val for k, val in tab.items() if k != "type"}
    try:
        sig = inspect.signature(cls)
    except (TypeError, ValueError):  # pragma: no cover - builtins without a signature
        sig = None
    if sig is not None:
        takes_kw = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
        for k in params:
            if k not in sig.parameters and not takes_kw:
                known = [p for p in sig.parameters if p not in ("state_names", "input_names")]
                raise ck.fail(f"{key}.{k}", f"{cls.__name__} takes no parameter {k!r}; "
                                            f"it takes {known}")
    try:
        return cls(**params)
    except QPFormationError as exc:
        raise ck.fail(key, str(exc)) from None
    except (TypeError, ValueError) as exc:
        raise ck.fail(key, f"{cls.__name__}: {exc}") from None


def _fault_types() -> dict[str, type[Fault]]:
    return {n: getattr(faults_module, n) for n in faults_module.__all__
            if n != "Fault" and isinstance(getattr(faults_module, n), type)
            and issubclass(getattr(faults_module, n), Fault)}


def _fault_class(ck: _Checker, value: Any, key: str) -> type[Fault]:
    """The fault class of :mod:`qpformation.faults` that ``value`` names (``stop``, ...)."""
    name = ck.string(value, key)
    types = _fault_types()
    for n, cls in types.items():
        if _norm(n) == _norm(name):
            return cls
    raise ck.fail(key, f"unknown fault {name!r}; known: "
                       f"{sorted(_kebab(n) for n in types)}")


def _kebab(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "-", name).lower()


def _make_fault(cls: type[Fault], robot: str, start: float, duration: float,
                params: Mapping[str, Any]) -> Fault:
    """``cls`` acting on ``robot`` from ``start`` [s] for ``duration`` [s] (Fail: for good)."""
    if cls is Fail or issubclass(cls, Fail):
        return cls(robot, start, **params)  # type: ignore[call-arg]
    return cls(robot, start, duration, **params)  # type: ignore[call-arg]


def _build_faults(ck: _Checker, value: Any, key: str, robots: Sequence[str]) -> list[Fault]:
    if not isinstance(value, list):
        raise ck.fail(key, f"expected an array of tables, got {_show(value)}")
    out: list[Fault] = []
    for k, item in enumerate(value):
        fk = f"{key}[{k}]"
        tab = ck.table(item, fk)
        cls = _fault_class(ck, tab.get("type", "stop"), f"{fk}.type")
        fields = [p for p in inspect.signature(cls).parameters if p not in ("robot", "start",
                                                                          "duration", "at")]
        timing = {"start", "at"} if issubclass(cls, Fail) else {"start", "duration"}
        ck.keys(tab, {"type", "robot"} | timing | set(fields), fk)
        robot = ck.string(ck.required(tab, "robot", fk), f"{fk}.robot")
        if robot not in robots:
            raise ck.fail(f"{fk}.robot", f"unknown robot {robot!r}; robots are {list(robots)}")
        when = "at" if "at" in tab else "start"
        start = ck.number(tab.get(when, 0.0), f"{fk}.{when}", nonnegative=True)
        dur = ck.number(tab.get("duration", "inf"), f"{fk}.duration", positive=True,
                        allow_inf=True)
        params = {p: ck.number(tab[p], f"{fk}.{p}") if not isinstance(tab[p], (str, bool))
                  else tab[p] for p in fields if p in tab}
        try:
            out.append(_make_fault(cls, robot, start, dur, params))
        except QPFormationError as exc:
            raise ck.fail(fk, str(exc)) from None
        except TypeError as exc:
            raise ck.fail(fk, f"{cls.__name__}: {exc}") from None
    return out


def _robot_names_of(ck: _Checker, scen: Mapping[str, Any]) -> list[str]:
    init = ck.table(ck.required(scen, "initial", "scenario"), "scenario.initial")
    if not init:
        raise ck.fail("scenario.initial", "expected at least one robot")
    return list(init)


def _full_scenario(ck: _Checker, scen: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments of :class:`Scenario` from a full definition."""
    ck.keys(scen, _FULL_SCENARIO_KEYS, "scenario")
    robots = _robot_names_of(ck, scen)
    init = {r: ck.point(p, f"scenario.initial.{r}")
            for r, p in ck.table(scen["initial"], "scenario.initial").items()}
    ft = ck.table(ck.required(scen, "formation", "scenario"), "scenario.formation")
    ck.keys(ft, {"lead", "goal", "edges"}, "scenario.formation")
    lead = ck.string(ck.required(ft, "lead", "scenario.formation"), "scenario.formation.lead")
    if lead not in robots:
        raise ck.fail("scenario.formation.lead", f"unknown robot {lead!r}; robots are {robots}")
    goal = ck.point(ck.required(ft, "goal", "scenario.formation"), "scenario.formation.goal")
    edges_v = ft.get("edges", [])
    if not isinstance(edges_v, list):
        raise ck.fail("scenario.formation.edges", f"expected an array of [leader, follower, "
                                                  f"[dx, dy]], got {_show(edges_v)}")
    edges = []
    for k, e in enumerate(edges_v):
        ek = f"scenario.formation.edges[{k}]"
        if isinstance(e, Mapping):
            ck.keys(e, {"leader", "follower", "offset"}, ek)
            e = [ck.required(e, "leader", ek), ck.required(e, "follower", ek),
                 ck.required(e, "offset", ek)]
        if not isinstance(e, list) or len(e) != 3:
            raise ck.fail(ek, f"expected [leader, follower, [dx, dy]], got {_show(e)}")
        a = ck.string(e[0], f"{ek}[0]")
        b = ck.string(e[1], f"{ek}[1]")
        for i, r in ((0, a), (1, b)):
            if r not in robots:
                raise ck.fail(f"{ek}[{i}]", f"unknown robot {r!r}; robots are {robots}")
        edges.append((a, b, ck.point(e[2], f"{ek}[2]")))
    try:
        formation = FormationGraph(lead=lead, goal=goal, edges=tuple(edges))
    except QPFormationError as exc:
        raise ck.fail("scenario.formation", str(exc)) from None
    cons_v = scen.get("constraints", [])
    if not isinstance(cons_v, list):
        raise ck.fail("scenario.constraints", f"expected an array of tables, got "
                                              f"{_show(cons_v)}")
    cons: list[Constraint] = []
    for k, c in enumerate(cons_v):
        key = f"scenario.constraints[{k}]"
        tab = ck.table(c, key)
        kind = ck.string(tab.get("type", "range"), f"{key}.type")
        if kind != "range":
            raise ck.fail(f"{key}.type", f"unknown constraint {kind!r}; experiment files "
                                         "support \"range\" (user constraints need Python)")
        ck.keys(tab, {"type", "source", "target", "radius", "critical_radius"}, key)
        src = ck.string(ck.required(tab, "source", key), f"{key}.source")
        tgt = ck.string(ck.required(tab, "target", key), f"{key}.target")
        for role, r in (("source", src), ("target", tgt)):
            if r not in robots:
                raise ck.fail(f"{key}.{role}", f"unknown robot {r!r}; robots are {robots}")
        radius = ck.number(ck.required(tab, "radius", key), f"{key}.radius", positive=True)
        rc = ck.number(ck.required(tab, "critical_radius", key), f"{key}.critical_radius",
                       positive=True)
        try:
            cons.append(RangeConstraint(src, tgt, radius=radius, critical_radius=rc))
        except QPFormationError as exc:
            raise ck.fail(key, str(exc)) from None
    return {"formation": formation, "constraints": ConstraintGraph(tuple(cons)),
            "initial": init}


def _common(ck: _Checker, scen: Mapping[str, Any], robots: Sequence[str] | None
            ) -> dict[str, Any]:
    """The keys shared by built-in and full scenarios, as keyword arguments."""
    kw: dict[str, Any] = {}
    if "name" in scen:
        kw["name"] = ck.string(scen["name"], "scenario.name")
    if "duration" in scen:
        kw["duration"] = ck.number(scen["duration"], "scenario.duration", positive=True)
    if "dt" in scen:
        kw["dt"] = ck.number(scen["dt"], "scenario.dt", positive=True)
    if "dt" in kw and "duration" in kw and kw["dt"] > kw["duration"]:
        raise ck.fail("scenario.dt", f"must not exceed scenario.duration ({kw['duration']}), "
                                     f"got {kw['dt']}")
    if "robot" in scen:
        kw["robot"] = _build_model(ck, scen["robot"], "scenario.robot", dynamics, "",
                                   _MODEL_ALIASES, "robot model")
        if not isinstance(kw["robot"], dynamics.RobotModel):
            raise ck.fail("scenario.robot.type", f"{type(kw['robot']).__name__} is not a "
                                                 "robot model")
    if "sensing" in scen:
        kw["sensing"] = _build_model(ck, scen["sensing"], "scenario.sensing", sensing,
                                     "Sensing", _SENSING_ALIASES, "sensing model")
    if "headings" in scen:
        hd = ck.table(scen["headings"], "scenario.headings")
        kw["headings"] = {r: ck.number(h, f"scenario.headings.{r}") for r, h in hd.items()}
        if robots is not None:
            for r in hd:
                if r not in robots:
                    raise ck.fail(f"scenario.headings.{r}", f"unknown robot {r!r}; robots "
                                                            f"are {list(robots)}")
    return kw


def _builtin_overrides(ck: _Checker, scen: Mapping[str, Any], fn: Callable[..., Scenario],
                       builtin: str) -> dict[str, Any]:
    sig = inspect.signature(fn)
    params = {p.name: p for p in sig.parameters.values()
              if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)}
    kw: dict[str, Any] = {}
    for k, val in scen.items():
        if k == "builtin" or k in _COMMON_SCENARIO_KEYS:
            continue
        if k not in params or k in ("robot", "faults"):
            allowed = sorted((set(params) - {"robot", "faults"}) | _COMMON_SCENARIO_KEYS
                             | {"builtin"})
            raise ck.fail(f"scenario.{k}", f"unknown key for builtin {builtin!r}; expected "
                                           f"one of {allowed}")
        default = params[k].default
        if k.endswith("_robot"):
            if val is not False and not isinstance(val, str):
                raise ck.fail(f"scenario.{k}", f"expected a robot name or false, got "
                                               f"{_show(val)}")
            kw[k] = None if val is False else val  # TOML has no null: false means "none"
            continue
        if isinstance(default, bool):
            if not isinstance(val, bool):
                raise ck.fail(f"scenario.{k}", f"expected a boolean, got {_show(val)}")
        elif isinstance(default, int) or (k == "n" and default is inspect.Parameter.empty):
            ck.integer(val, f"scenario.{k}")
        elif isinstance(default, float):
            ck.number(val, f"scenario.{k}")
        elif isinstance(default, tuple):
            val = list(ck.point(val, f"scenario.{k}"))
        kw[k] = val
    return kw


def _build_scenario(ck: _Checker, scen_v: Any, sweep: _Sweep, rng: np.random.Generator,
                    seed: int, instance: int) -> Scenario:
    scen = ck.table(scen_v, "scenario")
    builtin = scen.get("builtin")
    if builtin is not None:
        builtin = ck.string(builtin, "scenario.builtin")
        if builtin not in BUILTIN_SCENARIOS:
            raise ck.fail("scenario.builtin", f"unknown builtin scenario {builtin!r}; known: "
                                              f"{sorted(BUILTIN_SCENARIOS)}")
        for k in ("formation", "initial", "constraints"):
            if k in scen:
                raise ck.fail(f"scenario.{k}", "a builtin scenario takes overrides, not a "
                                               "full definition; drop scenario.builtin or this key")
        fn = BUILTIN_SCENARIOS[builtin]
        kw = _builtin_overrides(ck, scen, fn, builtin)
        kw.update(_common(ck, scen, None))
        if builtin == "random_tree":
            if sweep.robots is not None:
                kw["n"] = int(rng.integers(sweep.robots[0], sweep.robots[1] + 1))
            elif "n" not in kw:
                raise ck.fail("scenario.n", "missing key (or give sweep.robots)")
            if "seed" not in kw:
                kw["seed"] = seed
            if "name" not in kw:
                kw["name"] = f"random_tree_{kw['n']}_{instance}"
        faults_v = scen.get("faults")
        if faults_v is not None:
            kw["faults"] = []  # checked against the robots once they are known
        try:
            base = fn(**kw)
        except QPFormationError as exc:
            raise ck.fail("scenario", str(exc)) from None
        except TypeError as exc:
            missing = re.search(r"argument: '(\w+)'", str(exc))
            if missing:
                raise ck.fail(f"scenario.{missing.group(1)}", "missing key") from None
            raise ck.fail("scenario", f"{builtin}: {exc}") from None
        if faults_v is not None:
            faults = _build_faults(ck, faults_v, "scenario.faults", base.robots)
            base = _replace(ck, base, faults=tuple(faults))
    else:
        kw = _full_scenario(ck, scen)
        kw.update(_common(ck, scen, list(kw["initial"])))
        robots = list(kw["initial"])
        if "faults" in scen:
            kw["faults"] = tuple(_build_faults(ck, scen["faults"], "scenario.faults", robots))
        kw.setdefault("name", "scenario")
        try:
            base = Scenario(**kw)
        except QPFormationError as exc:
            raise ck.fail("scenario", str(exc)) from None
    return _randomise(ck, base, sweep, rng)


def _replace(ck: _Checker, scen: Scenario, **changes: Any) -> Scenario:
    try:
        return scen.replace(**changes)
    except QPFormationError as exc:
        raise ck.fail("scenario", str(exc)) from None


def _randomise(ck: _Checker, base: Scenario, sweep: _Sweep, rng: np.random.Generator
               ) -> Scenario:
    """Apply the sweep's perturbation and random faults to one instance."""
    changes: dict[str, Any] = {}
    if sweep.perturb > 0:
        q = base.initial_positions() + rng.uniform(-sweep.perturb, sweep.perturb,
                                                   size=(base.network.n, 2))
        changes["initial"] = {r: (float(q[k, 0]), float(q[k, 1]))
                              for k, r in enumerate(base.robots)}
    f = sweep.faults
    if f is not None:
        if f.robots == "all":
            pool = list(base.robots)
        elif f.robots == "followers":
            pool = [r for r in base.robots if r != base.formation.lead]
        else:
            pool = list(f.robots)
            for r in pool:
                if r not in base.robots:
                    raise ck.fail("sweep.faults.robots", f"unknown robot {r!r}; robots are "
                                                         f"{list(base.robots)}")
        count = int(rng.integers(f.count[0], f.count[1] + 1))
        count = min(count, len(pool))
        chosen: list[int] = (rng.choice(len(pool), size=count, replace=False).tolist()
                             if count else [])
        new: list[Fault] = []
        for idx in chosen:
            robot = pool[int(idx)]
            start = float(rng.uniform(*f.start))
            dur = f.duration[0] if f.duration[0] == f.duration[1] else float(
                rng.uniform(*f.duration))
            cls = _fault_types()[f.kind]
            params = {"factor": float(rng.uniform(*f.factor))} if f.kind == "Slow" else {}
            new.append(_make_fault(cls, robot, start, dur, params))
        changes["faults"] = tuple(base.faults) + tuple(new)
    return _replace(ck, base, **changes) if changes else base
