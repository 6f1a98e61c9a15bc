"""Experiment specifications: TOML text to frozen, validated specs.

The file format, with every table and key it accepts, is documented in
``docs/experiments.md``. :func:`parse_spec` checks the ``[experiment]``, ``[sweep]`` and
``[[controllers]]`` tables (every key; an error names the file and the key) and keeps
the ``[scenario]`` table for :mod:`qpformation.experiment.build`, which builds the
scenario instances. Types are looked up in one registry per kind,
:data:`ROBOT_MODELS`, :data:`SENSING_MODELS` and :data:`FAULTS`, and every scenario
instance gets its own seed, derived from the experiment's seed alone
(:func:`instance_seed`).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import limits
from .._validate import check_nesting, did_you_mean
from ..controllers.base import Controller
from ..controllers.registry import controller_names, make_controller
from ..errors import (
    ExperimentError,
    InvalidTypeError,
    QPFormationError,
    ResourceLimitError,
)
from ..model.cars import CarLike, Unicycle
from ..model.faults import Fail, Fault, SensorDropout, Slow, Stop
from ..model.robots import SingleIntegrator
from ..model.sensing import PerfectSensing, Sensing
from ..model.world import DEFAULT_KAPPA
from .checker import (
    EXPERIMENT_KEYS,
    SWEEP_FAULT_KEYS,
    SWEEP_KEYS,
    SWEEP_WORLD_KEYS,
    TOP_KEYS,
    Checker,
    lookup_at,
    show,
)

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10: the same parser, as a package
    import tomli as tomllib

__all__ = [
    "FAULTS", "ROBOT_MODELS", "SENSING_MODELS", "ControllerSpec", "ExperimentSpec", "SweepFaults",
    "SweepSpec", "SweepWorld", "instance_seed", "parse_spec",
]

#: Built-in scenarios drawn from the instance's seed, whose team size a sweep may draw
#: (``sweep.robots``).
RANDOM_TEAMS = ("random_tree", "random_faulted_tree", "room")

ROBOT_MODELS: dict[str, type] = {
    "single-integrator": SingleIntegrator,
    "unicycle": Unicycle,
    "car": CarLike,
}
"""Robot models by experiment name (``scenario.robot.type``)."""

SENSING_MODELS: dict[str, type] = {
    "perfect": PerfectSensing,
    "noisy": Sensing,
}
"""Sensing models by experiment name (``scenario.sensing.type``)."""

FAULTS: dict[str, type[Fault]] = {
    "stop": Stop,
    "slow": Slow,
    "fail": Fail,
    "sensor-dropout": SensorDropout,
}
"""Faults by experiment name (``scenario.faults[k].type``, ``sweep.faults.type``)."""




# --------------------------------------------------------------------------- checks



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
    instances : int
        It runs on the scenario instances ``0 .. instances - 1`` (``[[controllers]]
        instances``; the parser gives every instance of the sweep where the key is
        absent, 1 is the default of a spec built by hand). The first ones, not a
        sample: the instances it runs are ones every other controller runs too
        (unless that one is limited to fewer), so a comparison on the instances two
        controllers share is exact.

    Examples
    --------
    >>> from qpformation.experiment import ControllerSpec
    >>> spec = ControllerSpec(label="qp:sampled", name="qp-exact", params={"safety": "sampled"})
    >>> spec.label, spec.instances
    ('qp:sampled', 1)
    """

    label: str
    name: str
    params: dict[str, Any] = field(default_factory=dict)
    instances: int = 1

    def make(self) -> Controller:
        """A fresh controller."""
        return make_controller(self.name, **self.params)


@dataclass(frozen=True)
class SweepFaults:
    """The random faults of a sweep (``[sweep.faults]``); ranges are ``(low, high)``.

    Attributes
    ----------
    kind : type
        The fault class (:data:`FAULTS`).
    count : (int, int)
        Faults per instance.
    robots : str or tuple of str
        ``"followers"``, ``"all"`` or robot names.
    start, duration : (float, float)
        Start [s] and duration [s] (``inf``: for good).
    factor : (float, float)
        Speed factor of a ``slow`` fault [dimensionless].
    """

    kind: type[Fault]
    count: tuple[int, int]
    robots: str | tuple[str, ...]
    start: tuple[float, float]
    duration: tuple[float, float]
    factor: tuple[float, float]


@dataclass(frozen=True)
class SweepWorld:
    """A random sphere world per instance (``[sweep.world]``); ranges are ``(low, high)``.

    Attributes
    ----------
    obstacles : (int, int)
        Number of disk obstacles, drawn uniformly (inclusive).
    radius : (float, float)
        Each obstacle's radius [m], drawn uniformly.
    border : float
        The world's bounds: the disk centred midway between the lead's start and its
        goal that holds every robot's start and set-point at the goal with ``border``
        [m] to spare.
    gap : float
        Least distance [m] between two obstacles and between an obstacle and the bounds.
    clearance : float
        Least distance [m] from an obstacle to every robot's start and to every
        set-point with the lead at its goal.
    keep_out : float or None
        As ``[scenario.world] keep_out``: every robot keeps out of every obstacle, critical
        ``keep_out`` [m] from its edge (None: no obstacle constraints).
    kappa : float
        ``κ`` of the navigation function [dimensionless] (default
        :data:`~qpformation.DEFAULT_KAPPA`).
    attempts : int
        Worlds drawn at most per instance: a world whose navigation function has a
        minimum other than the goal (:meth:`~qpformation.NavigationFunction.check`) is
        drawn again.
    """

    obstacles: tuple[int, int]
    radius: tuple[float, float]
    border: float = 2.0
    gap: float = 0.3
    clearance: float = 0.5
    keep_out: float | None = None
    kappa: float = DEFAULT_KAPPA
    attempts: int = 20


@dataclass(frozen=True)
class SweepSpec:
    """A sweep (``[sweep]``): many scenario instances.

    Attributes
    ----------
    instances : int
        Scenario instances.
    robots : (int, int) or None
        Team-size range of ``random_tree`` instances.
    perturb : float
        Uniform jitter of every initial position [m].
    faults : SweepFaults or None
        Random faults per instance.
    world : SweepWorld or None
        A random sphere world per instance.
    models : tuple of (dict, float) or None
        Robot models to draw from (``[[sweep.models]]``): each a robot table
        (``{type = ..., ...}``) and its share (a weight > 0).
    models_per : {"robot", "team"}
        Whether each robot draws its own model (a mixed team) or each instance one for
        its whole team.
    headings : {"given", "random"}
        ``"random"``: every robot's initial heading uniform in ``[−π, π)`` [rad].
    """

    instances: int = 1
    robots: tuple[int, int] | None = None
    perturb: float = 0.0
    faults: SweepFaults | None = None
    world: SweepWorld | None = None
    models: tuple[tuple[dict[str, Any], float], ...] | None = None
    models_per: str = "robot"
    headings: str = "given"


def instance_seed(seed: int, instance: int) -> int:
    """The seed of scenario instance ``instance`` of an experiment with seed ``seed``.

    It is the first word of ``numpy.random.SeedSequence(seed, spawn_key=(instance,))``
    (the ``instance``-th child of ``SeedSequence(seed).spawn``), so it depends on
    nothing but the two integers.

    Examples
    --------
    >>> from qpformation.experiment import instance_seed
    >>> instance_seed(2026, 0) == instance_seed(2026, 0) != instance_seed(2026, 1)
    True
    """
    ss = np.random.SeedSequence(seed, spawn_key=(instance,))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


@dataclass(frozen=True)
class ExperimentSpec:
    """A validated experiment file: a scenario recipe, controllers and a sweep.

    :func:`parse_spec` makes one; :class:`qpformation.experiment.build.Experiment`
    adds the scenario instances. It holds only plain data (it pickles to worker
    processes and Dask workers).

    Attributes
    ----------
    name : str
        The experiment's name (``[experiment] name``, default the file's stem).
    seed : int
        The experiment's seed; instance seeds derive from it (:func:`instance_seed`).
    description : str
    controllers : tuple of ControllerSpec
        In file order; each runs on its first ``instances`` scenario instances.
    instances : int
        Number of scenario instances (1 without a sweep).
    runs : int
        Number of runs (each controller's instances, summed).
    source : str
        Where it was read from (used in messages).
    data : dict
        The parsed TOML document.

    Examples
    --------
    >>> from qpformation.experiment import ExperimentSpec, load_experiment
    >>> spec = load_experiment("paper")
    >>> isinstance(spec, ExperimentSpec), len(spec.fingerprint())
    (True, 16)
    """

    name: str
    seed: int
    description: str
    controllers: tuple[ControllerSpec, ...]
    source: str
    data: dict[str, Any]
    _sweep: SweepSpec = field(repr=False)

    @property
    def instances(self) -> int:
        """Number of scenario instances."""
        return self._sweep.instances

    @property
    def runs(self) -> int:
        """Number of runs: each controller's instances (``[[controllers]] instances``)."""
        return sum(c.instances for c in self.controllers)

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
        """Refuse an instance index out of range."""
        if isinstance(instance, bool) or not isinstance(instance, (int, np.integer)) \
                or not 0 <= instance < self.instances:
            raise ExperimentError(f"{self.source}: instance must be an integer in "
                                  f"[0, {self.instances - 1}], got {instance!r}")


# --------------------------------------------------------------------------- files

"""The folder of the experiment files that ship with the package."""




def parse_spec(text: str, source: str = "<experiment>",
               default_name: str = "experiment") -> ExperimentSpec:
    """Validate the tables of an experiment given as TOML text.

    Parameters
    ----------
    text : str
        The TOML document.
    source : str
        Where it was read from (the messages start with it).
    default_name : str
        The experiment's name when ``[experiment] name`` is absent.

    Raises
    ------
    ExperimentError
        Naming ``source`` and the key at fault. The scenario table is checked when
        an instance is built (:mod:`qpformation.experiment.build`).
    """
    ck = Checker(source)
    if not isinstance(text, str):
        raise InvalidTypeError(f"{source}: the experiment must be TOML text (str), got "
                               f"{type(text).__name__}")
    try:
        doc = tomllib.loads(text.removeprefix("\ufeff"))
    except tomllib.TOMLDecodeError as exc:
        raise ExperimentError(f"{source}: not a TOML file ({exc})") from None
    except RecursionError:           # arrays or inline tables nested thousands deep
        raise ExperimentError(f"{source}: lists and tables nested more than "
                              f"{limits.MAX_NESTING} deep (qpformation.limits.MAX_NESTING)"
                              ) from None
    check_nesting(doc, source, ExperimentError)
    ck.keys(doc, TOP_KEYS, "")
    exp = ck.table(doc.get("experiment", {}), "experiment")
    ck.keys(exp, EXPERIMENT_KEYS, "experiment")
    name = ck.string(exp.get("name", default_name), "experiment.name")
    if not name.isprintable():
        raise ck.fail("experiment.name", f"must be printable (no line breaks or control "
                                         f"characters), got {name!r}")
    seed = ck.integer(exp.get("seed", 0), "experiment.seed", minimum=0)
    description = exp.get("description", "")
    if not isinstance(description, str):
        raise ck.fail("experiment.description", f"expected a string, got {show(description)}")
    scen = ck.table(ck.required(doc, "scenario", ""), "scenario")
    sweep = _parse_sweep(ck, doc.get("sweep"), scen)
    controllers = _parse_controllers(ck, ck.required(doc, "controllers", ""),
                                     sweep.instances, "sweep" in doc)
    data = dict(doc)
    data["__text__"] = text
    return ExperimentSpec(name=name, seed=seed, description=description,
                          controllers=controllers, source=source, data=data, _sweep=sweep)


#: Keys of a ``[[controllers]]`` table that are not the controller's parameters.
_CONTROLLER_KEYS = ("name", "label", "instances")


def _parse_controllers(ck: Checker, value: Any, instances: int, sweep: bool
                       ) -> tuple[ControllerSpec, ...]:
    """``[[controllers]]``; ``instances`` is the sweep's (1 without ``[sweep]``)."""
    if not isinstance(value, list) or not value:
        raise ck.fail("controllers", f"expected a non-empty array of tables or names, "
                                     f"got {show(value)}")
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
        params = {p: val for p, val in tab.items() if p not in _CONTROLLER_KEYS}
        runs_on = _controller_instances(ck, tab, f"{key}.instances", instances, sweep)
        kind = name.partition(":")[0]
        if kind not in controller_names():
            raise ck.fail(f"{key}.name", f"unknown controller {name!r}; "
                                         f"{did_you_mean(kind, controller_names())}known: "
                                         f"{controller_names()}")
        try:
            make_controller(name, **params)
        except QPFormationError as exc:
            raise ck.fail(f"{key}.name", str(exc)) from None
        except (TypeError, ValueError) as exc:
            raise ck.fail(key, f"controller {name!r}: {exc}") from None
        if any(s.label == label for s in specs):
            raise ck.fail(f"{key}.label", f"duplicate controller label {label!r}; give each "
                                          "controller a distinct label")
        specs.append(ControllerSpec(label, name, params, runs_on))
    return tuple(specs)


def _controller_instances(ck: Checker, tab: Mapping[str, Any], key: str, instances: int,
                          sweep: bool) -> int:
    """``[[controllers]] instances``: the first instances a controller runs on."""
    if "instances" not in tab:
        return instances
    n = ck.integer(tab["instances"], key, minimum=1)
    if not sweep and n != 1:
        raise ck.fail(key, f"must be 1 without a [sweep] (the experiment has one scenario "
                           f"instance), got {n}")
    if n > instances:
        raise ck.fail(key, f"must be <= sweep.instances ({instances}), got {n}")
    return n


def _parse_sweep(ck: Checker, value: Any, scen: Mapping[str, Any]) -> SweepSpec:
    if value is None:
        return SweepSpec()
    tab = ck.table(value, "sweep")
    ck.keys(tab, SWEEP_KEYS, "sweep")
    asked = tab.get("instances", 1)
    if isinstance(asked, (int, float)) and not isinstance(asked, bool) and math.isfinite(asked):
        try:
            limits.check_instances(asked)
        except ResourceLimitError as exc:  # a limit, named with the file and the key
            raise ResourceLimitError(f"{ck.source}: sweep.instances: {exc}") from None
    instances = ck.integer(asked, "sweep.instances", minimum=1)
    robots = None
    if "robots" in tab:
        if scen.get("builtin") not in RANDOM_TEAMS:
            raise ck.fail("sweep.robots", "a team-size range needs scenario.builtin = "
                                          "\"random_tree\", \"random_faulted_tree\" or \"room\"")
        if "n" in scen:
            raise ck.fail("scenario.n", "give either scenario.n or sweep.robots, not both")
        robots = ck.int_interval(tab["robots"], "sweep.robots", minimum=1)
    perturb = ck.number(tab.get("perturb", 0.0), "sweep.perturb", nonnegative=True)
    faults = None
    if "faults" in tab:
        ft = ck.table(tab["faults"], "sweep.faults")
        ck.keys(ft, SWEEP_FAULT_KEYS, "sweep.faults")
        kind = lookup_at(ck, FAULTS, ft.get("type", "stop"), "sweep.faults.type", "fault")
        count = ck.int_interval(ft.get("count", 1), "sweep.faults.count", minimum=0)
        if count[1] > limits.MAX_FAULTS:
            raise ck.fail("sweep.faults.count", f"{count[1]:,} faults per instance, over the "
                                                f"limit of {limits.MAX_FAULTS:,} "
                                                "(qpformation.limits.MAX_FAULTS)")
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
                                                 f"of robot names, got {show(who)}")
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
        if "factor" in ft and not issubclass(kind, Slow):
            raise ck.fail("sweep.faults.factor", "only a \"slow\" fault takes a factor")
        faults = SweepFaults(kind, count, rob, start, dur, factor)
    world = _parse_sweep_world(ck, tab["world"], scen) if "world" in tab else None
    models = None
    if "models" in tab:
        if "robot" in scen or "robots" in scen:
            raise ck.fail("sweep.models", "the sweep draws the robot models: drop "
                                          "scenario.robot and scenario.robots")
        items = tab["models"]
        if not isinstance(items, list) or not items:
            raise ck.fail("sweep.models", f"expected a non-empty array of robot tables "
                                          f"({{type = ..., share = ...}}), got {show(items)}")
        drawn = []
        for i, item in enumerate(items):
            key = f"sweep.models[{i}]"
            mt = dict(ck.table(item, key))
            ck.required(mt, "type", key)
            share = ck.number(mt.pop("share", 1.0), f"{key}.share", positive=True)
            drawn.append((mt, share))
        models = tuple(drawn)
    per = tab.get("models_per", "robot")
    if per not in ("robot", "team"):
        raise ck.fail("sweep.models_per", f"expected \"robot\" or \"team\", got {show(per)}")
    if "models_per" in tab and models is None:
        raise ck.fail("sweep.models_per", "needs sweep.models")
    heads = tab.get("headings", "given")
    if heads not in ("given", "random"):
        raise ck.fail("sweep.headings", f"expected \"given\" or \"random\", got {show(heads)}")
    return SweepSpec(instances, robots, perturb, faults, world, models, per, heads)


def _parse_sweep_world(ck: Checker, value: Any, scen: Mapping[str, Any]) -> SweepWorld:
    """``[sweep.world]``: a random sphere world per instance."""
    key = "sweep.world"
    tab = ck.table(value, key)
    ck.keys(tab, SWEEP_WORLD_KEYS, key)
    if "world" in scen:
        raise ck.fail(key, "give either scenario.world (one world) or sweep.world (a random "
                           "world per instance), not both")
    count = ck.int_interval(ck.required(tab, "obstacles", key), f"{key}.obstacles", minimum=0)
    radius = ck.interval(ck.required(tab, "radius", key), f"{key}.radius", positive=True)
    border = ck.number(tab.get("border", 2.0), f"{key}.border", positive=True)
    gap = ck.number(tab.get("gap", 0.3), f"{key}.gap", positive=True)
    clearance = ck.number(tab.get("clearance", 0.5), f"{key}.clearance", positive=True)
    keep_out = (ck.number(tab["keep_out"], f"{key}.keep_out", positive=True)
                if "keep_out" in tab else None)
    if keep_out is not None and keep_out >= clearance:
        raise ck.fail(f"{key}.keep_out", f"must be smaller than {key}.clearance ({clearance}), "
                                         f"got {keep_out}: every robot must start outside "
                                         "the critical band of every obstacle")
    kappa = ck.number(tab.get("kappa", DEFAULT_KAPPA), f"{key}.kappa", positive=True)
    attempts = ck.integer(tab.get("attempts", 20), f"{key}.attempts", minimum=1)
    return SweepWorld(count, radius, border, gap, clearance, keep_out, kappa, attempts)

