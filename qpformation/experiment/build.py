"""Building experiments: validated specs to scenario instances and sweeps.

:func:`load_experiment` and :func:`parse_experiment` return an :class:`Experiment`:
the spec of :mod:`qpformation.experiment.spec` that also builds its scenario
instances (:meth:`Experiment.scenario`), deterministically from the experiment's
seed. Values are checked by the constructors they reach (``Scenario``,
``FormationGraph``, ``RangeConstraint``, the robot, sensing and fault classes);
their errors are wrapped with the file and the TOML key.
"""

from __future__ import annotations

import inspect
import re
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from .._validate import did_you_mean
from ..errors import QPFormationError, QPFormationWarning
from ..model import library as scenarios
from ..model.constraints import Constraint, RangeConstraint
from ..model.faults import Fail, Fault
from ..model.graphs import ConstraintGraph, FormationGraph
from ..model.obstacles import CollisionConstraint, ObstacleConstraint
from ..model.robots import RobotModel
from ..model.scenario import Scenario
from ..model.world import DEFAULT_KAPPA, NavigationFunction, SphereWorld
from .checker import COMMON_SCENARIO_KEYS, FULL_SCENARIO_KEYS, Checker, lookup_at, show
from .draws import collision_pairs, make_fault, random_world, randomise
from .files import read_experiment
from .spec import (
    FAULTS,
    RANDOM_TEAMS,
    ROBOT_MODELS,
    SENSING_MODELS,
    ExperimentSpec,
    SweepSpec,
    instance_seed,
    parse_spec,
)

__all__ = ["BUILTIN_SCENARIOS", "Experiment", "load_experiment", "parse_experiment"]

BUILTIN_SCENARIOS: dict[str, Callable[..., Scenario]] = {
    "paper_line": scenarios.paper_line,
    "paper_fig1": scenarios.paper_fig1,
    "random_tree": scenarios.random_tree,
    "random_faulted_tree": scenarios.random_faulted_tree,
    "circle_swap": scenarios.circle_swap,
    "crossing": scenarios.crossing,
    "room": scenarios.room,
    "formations_passing": scenarios.formations_passing,
}
"""Built-in scenarios by experiment name (keyword overrides go to these functions)."""


class Experiment(ExperimentSpec):
    """A validated experiment that builds its scenario instances.

    Make one with :func:`load_experiment` or :func:`parse_experiment`; the fields
    are those of :class:`~qpformation.experiment.spec.ExperimentSpec` (``name``,
    ``seed``, ``description``, ``controllers``, ``source``, ``data``, and the
    properties ``instances``, ``is_sweep``, ``text``, ``fingerprint()``).

    Examples
    --------
    >>> from qpformation.experiment import Experiment, load_experiment
    >>> experiment = load_experiment("sweep")
    >>> isinstance(experiment, Experiment), experiment.is_sweep
    (True, True)
    """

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
        ck = Checker(self.source)
        seed = instance_seed(self.seed, instance)
        rng = np.random.default_rng(np.random.SeedSequence(seed))
        sw = self._sweep
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", QPFormationWarning)
            scen = _build_scenario(ck, self.data["scenario"], sw, rng, seed, instance)
        msgs = [str(w.message) for w in caught if issubclass(w.category, QPFormationWarning)]
        return scen, msgs


def load_experiment(path: str | Path) -> Experiment:
    """Read and validate an experiment file, or a shipped experiment by name.

    Parameters
    ----------
    path : str or Path
        A TOML file, or a shipped experiment's name
        (:func:`~qpformation.experiment.spec.experiment_path`).

    Raises
    ------
    ExperimentError
        The file is missing, is not TOML, or a key is missing, unknown, of the wrong
        type or out of range; the message names the file and the key.

    Examples
    --------
    >>> from qpformation.experiment import load_experiment
    >>> experiment = load_experiment("paper")
    >>> experiment.name, [c.label for c in experiment.controllers][:3]
    ('paper', ['closed-form', 'qp-exact', 'qp-osqp'])
    """
    text, where = read_experiment(path)
    return parse_experiment(text, source=str(where), default_name=where.stem)


def parse_experiment(text: str, source: str = "<experiment>",
                     default_name: str = "experiment") -> Experiment:
    """Validate an experiment given as TOML text (see :func:`load_experiment`).

    Instance 0 is built once, so every error of the scenario table shows here.

    Examples
    --------
    >>> from qpformation.experiment import parse_experiment
    >>> experiment = parse_experiment('''
    ... [experiment]
    ... name = "mine"
    ... seed = 1
    ... [scenario]
    ... builtin = "paper_line"
    ... [[controllers]]
    ... name = "closed-form"
    ... ''')
    >>> experiment.name, experiment.instances, experiment.scenario(0).robots
    ('mine', 1, ('R1', 'R2', 'R3'))
    """
    spec = parse_spec(text, source, default_name)
    ex = Experiment(**{f.name: getattr(spec, f.name) for f in fields(spec)})
    ex.scenario(0)
    return ex


# --------------------------------------------------------------------------- building

def _build_model(ck: Checker, value: Any, key: str, registry: Mapping[str, type],
                 role: str) -> Any:
    """A model object from ``{type = NAME, keyword = value, ...}``."""
    tab = ck.table(value, key)
    cls = lookup_at(ck, registry, ck.required(tab, "type", key), f"{key}.type", role)
    params = {k: val for k, val in tab.items() if k != "type"}
    sig = inspect.signature(cls)
    takes_kw = any(p.kind is p.VAR_KEYWORD for p in sig.parameters.values())
    for k in params:
        if k not in sig.parameters and not takes_kw:
            known = list(sig.parameters)
            raise ck.fail(f"{key}.{k}", f"{cls.__name__} takes no parameter {k!r}; "
                                        f"{did_you_mean(k, known)}it takes {known}")
    try:
        return cls(**params)
    except QPFormationError as exc:
        raise ck.fail(key, str(exc)) from None
    except (TypeError, ValueError) as exc:
        raise ck.fail(key, f"{cls.__name__}: {exc}") from None




def _build_faults(ck: Checker, value: Any, key: str, robots: Sequence[str]) -> list[Fault]:
    if not isinstance(value, list):
        raise ck.fail(key, f"expected an array of tables, got {show(value)}")
    out: list[Fault] = []
    for k, item in enumerate(value):
        fk = f"{key}[{k}]"
        tab = ck.table(item, fk)
        cls = lookup_at(ck, FAULTS, tab.get("type", "stop"), f"{fk}.type", "fault")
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
            out.append(make_fault(cls, robot, start, dur, params))
        except QPFormationError as exc:
            raise ck.fail(fk, str(exc)) from None
        except TypeError as exc:
            raise ck.fail(fk, f"{cls.__name__}: {exc}") from None
    return out


def _robot_names_of(ck: Checker, scen: Mapping[str, Any]) -> list[str]:
    init = ck.table(ck.required(scen, "initial", "scenario"), "scenario.initial")
    if not init:
        raise ck.fail("scenario.initial", "expected at least one robot")
    return list(init)


def _full_scenario(ck: Checker, scen: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments of :class:`Scenario` from a full definition."""
    ck.keys(scen, FULL_SCENARIO_KEYS, "scenario")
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
                                                  f"[dx, dy]], got {show(edges_v)}")
    edges = []
    for k, e in enumerate(edges_v):
        ek = f"scenario.formation.edges[{k}]"
        if isinstance(e, Mapping):
            ck.keys(e, {"leader", "follower", "offset"}, ek)
            e = [ck.required(e, "leader", ek), ck.required(e, "follower", ek),
                 ck.required(e, "offset", ek)]
        if not isinstance(e, list) or len(e) != 3:
            raise ck.fail(ek, f"expected [leader, follower, [dx, dy]], got {show(e)}")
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
                                              f"{show(cons_v)}")
    cons: list[Constraint] = []
    for k, c in enumerate(cons_v):
        key = f"scenario.constraints[{k}]"
        tab = ck.table(c, key)
        kind = ck.string(tab.get("type", "range"), f"{key}.type")
        if kind in ("obstacle", "collision"):
            cons.append(_geometric_constraint(ck, tab, kind, key, robots))
            continue
        if kind != "range":
            raise ck.fail(f"{key}.type", f"unknown constraint {kind!r}; experiment files "
                                         "support \"range\", \"obstacle\" and \"collision\" "
                                         "(user constraints need Python)")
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


def _geometric_constraint(ck: Checker, tab: Mapping[str, Any], kind: str, key: str,
                          robots: Sequence[str]) -> Constraint:
    """An ``obstacle`` or ``collision`` constraint table."""
    names = ("robot",) if kind == "obstacle" else ("source", "target")
    params = (("center", "radius", "critical_radius") if kind == "obstacle"
              else ("min_distance", "critical_distance"))
    ck.keys(tab, {"type", *names, *params}, key)
    who = []
    for role in names:
        r = ck.string(ck.required(tab, role, key), f"{key}.{role}")
        if r not in robots:
            raise ck.fail(f"{key}.{role}", f"unknown robot {r!r}; robots are {list(robots)}")
        who.append(r)
    try:
        if kind == "obstacle":
            return ObstacleConstraint(
                who[0], ck.point(ck.required(tab, "center", key), f"{key}.center"),
                ck.number(ck.required(tab, "radius", key), f"{key}.radius", positive=True),
                ck.number(ck.required(tab, "critical_radius", key), f"{key}.critical_radius",
                          positive=True))
        return CollisionConstraint(
            who[0], who[1],
            ck.number(ck.required(tab, "min_distance", key), f"{key}.min_distance",
                      positive=True),
            ck.number(ck.required(tab, "critical_distance", key), f"{key}.critical_distance",
                      positive=True))
    except QPFormationError as exc:
        raise ck.fail(key, str(exc)) from None


def _world(ck: Checker, value: Any, base: Scenario) -> Scenario:
    """``base`` in the world of ``[scenario.world]`` (and its keep-out constraints)."""
    key = "scenario.world"
    tab = ck.table(value, key)
    ck.keys(tab, {"name", "bounds", "obstacles", "kappa", "keep_out"}, key)

    def disk(v: Any, k: str) -> tuple[tuple[float, float], float]:
        if not isinstance(v, list) or len(v) != 2:
            raise ck.fail(k, f"expected [[x, y], radius], got {show(v)}")
        return ck.point(v[0], f"{k}[0]"), ck.number(v[1], f"{k}[1]", positive=True)

    bounds = disk(ck.required(tab, "bounds", key), f"{key}.bounds")
    obs_v = tab.get("obstacles", [])
    if not isinstance(obs_v, list):
        raise ck.fail(f"{key}.obstacles", f"expected an array of [[x, y], radius], got "
                                          f"{show(obs_v)}")
    obstacles = [disk(o, f"{key}.obstacles[{k}]") for k, o in enumerate(obs_v)]
    name = ck.string(tab["name"], f"{key}.name") if "name" in tab else base.name
    kappa = (ck.number(tab["kappa"], f"{key}.kappa", positive=True) if "kappa" in tab
             else DEFAULT_KAPPA)
    try:
        world = SphereWorld(bounds=bounds, obstacles=obstacles, name=name)
        nav = NavigationFunction(world, base.trees[0].goal, kappa)
    except QPFormationError as exc:
        raise ck.fail(key, str(exc)) from None
    cons = list(base.constraints)
    if "keep_out" in tab:
        band = ck.number(tab["keep_out"], f"{key}.keep_out", positive=True)
        cons += [ObstacleConstraint(r, c, rad, rad + band)
                 for r in base.robots for c, rad in world.obstacles]
    return replaced(ck, base, world=nav, constraints=ConstraintGraph(tuple(cons)))


def _common(ck: Checker, scen: Mapping[str, Any], robots: Sequence[str] | None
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
        kw["robot"] = _robot_model(ck, scen["robot"], "scenario.robot")
    if "robots" in scen:
        tab = ck.table(scen["robots"], "scenario.robots")
        if not tab:
            raise ck.fail("scenario.robots", "expected a table of robot name to robot table, "
                                             "got an empty one")
        kw["_robots"] = {r: _robot_model(ck, m, f"scenario.robots.{r}") for r, m in tab.items()}
    if "sensing" in scen:
        kw["sensing"] = _build_model(ck, scen["sensing"], "scenario.sensing", SENSING_MODELS,
                                     "sensing model")
    if "headings" in scen:
        hd = ck.table(scen["headings"], "scenario.headings")
        kw["headings"] = {r: ck.number(h, f"scenario.headings.{r}") for r, h in hd.items()}
        if robots is not None:
            for r in hd:
                if r not in robots:
                    raise ck.fail(f"scenario.headings.{r}", f"unknown robot {r!r}; robots "
                                                            f"are {list(robots)}")
    return kw


def _robot_model(ck: Checker, value: Any, key: str) -> Any:
    """A robot model from its table ``{type = ..., ...}`` at ``key``."""
    model = _build_model(ck, value, key, ROBOT_MODELS, "robot model")
    if not isinstance(model, RobotModel):
        raise ck.fail(f"{key}.type", f"{type(model).__name__} is not a robot model")
    return model


def _per_robot(ck: Checker, base: Scenario, models: Mapping[str, Any], default: bool
               ) -> Scenario:
    """``base`` with ``[scenario.robots]``: each named robot's model, the rest ``robot``'s."""
    for r in models:
        if r not in base.robots:
            raise ck.fail(f"scenario.robots.{r}", f"unknown robot {r!r}; robots are "
                                                  f"{list(base.robots)}")
    missing = [r for r in base.robots if r not in models]
    if missing and not default:
        raise ck.fail("scenario.robots", f"no model for robot {missing[0]!r}"
                      + (f" (and {len(missing) - 1} more)" if len(missing) > 1 else "")
                      + ": name every robot, or give scenario.robot for the others")
    return replaced(ck, base, robot={r: models.get(r, base.robot) for r in base.robots})


def _drawn_models(ck: Checker, base: Scenario, sweep: SweepSpec, rng: np.random.Generator
                  ) -> Any:
    """``[[sweep.models]]``: one drawn model per robot (or for the team), by share."""
    assert sweep.models is not None
    tables, shares = zip(*sweep.models)
    p = np.asarray(shares, dtype=float)
    p = p / p.sum()
    models = [_robot_model(ck, t, f"sweep.models[{i}]") for i, t in enumerate(tables)]
    if sweep.models_per == "team":
        return models[int(rng.choice(len(models), p=p))]
    picks = rng.choice(len(models), size=base.network.n, p=p)
    return {r: models[int(k)] for r, k in zip(base.robots, picks)}


def _builtin_overrides(ck: Checker, scen: Mapping[str, Any], fn: Callable[..., Scenario],
                       builtin: str) -> dict[str, Any]:
    sig = inspect.signature(fn)
    params = {p.name: p for p in sig.parameters.values()
              if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)}
    kw: dict[str, Any] = {}
    for k, val in scen.items():
        if k == "builtin" or k in COMMON_SCENARIO_KEYS:
            continue
        if k not in params or k in ("robot", "faults"):
            allowed = sorted((set(params) - {"robot", "faults"}) | COMMON_SCENARIO_KEYS
                             | {"builtin"})
            raise ck.fail(f"scenario.{k}", f"unknown key for builtin {builtin!r}; expected "
                                           f"one of {allowed}")
        default = params[k].default
        if k.endswith("_robot"):
            if val is not False and not isinstance(val, str):
                raise ck.fail(f"scenario.{k}", f"expected a robot name or false, got "
                                               f"{show(val)}")
            kw[k] = None if val is False else val  # TOML has no null: false means "none"
            continue
        if isinstance(default, bool):
            if not isinstance(val, bool):
                raise ck.fail(f"scenario.{k}", f"expected a boolean, got {show(val)}")
        elif isinstance(default, int) or (k == "n" and default is inspect.Parameter.empty):
            ck.integer(val, f"scenario.{k}")
        elif isinstance(default, float):
            ck.number(val, f"scenario.{k}")
        elif isinstance(default, tuple) and default and all(isinstance(x, str)
                                                              for x in default):
            if not isinstance(val, list) or not val:
                raise ck.fail(f"scenario.{k}", f"expected a non-empty array of names, got "
                                               f"{show(val)}")
            val = tuple(ck.string(x, f"scenario.{k}[{i}]") for i, x in enumerate(val))
        elif isinstance(default, tuple) and len(default) == 2 and all(
                isinstance(x, int) and not isinstance(x, bool) for x in default):
            val = ck.int_interval(val, f"scenario.{k}", minimum=0)
        elif isinstance(default, tuple) and k == "goal":
            val = list(ck.point(val, f"scenario.{k}"))
        elif isinstance(default, tuple):                 # a range: fault_window, ...
            val = list(ck.interval(val, f"scenario.{k}"))
        kw[k] = val
    return kw


def _build_scenario(ck: Checker, scen_v: Any, sweep: SweepSpec, rng: np.random.Generator,
                    seed: int, instance: int) -> Scenario:
    scen = ck.table(scen_v, "scenario")
    builtin = scen.get("builtin")
    if builtin is not None:
        builtin = ck.string(builtin, "scenario.builtin")
        if builtin not in BUILTIN_SCENARIOS:
            raise ck.fail("scenario.builtin", f"unknown builtin scenario {builtin!r}; "
                                              f"{did_you_mean(builtin, list(BUILTIN_SCENARIOS))}"
                                              f"known: {sorted(BUILTIN_SCENARIOS)}")
        for k in ("formation", "initial", "constraints"):
            if k in scen:
                raise ck.fail(f"scenario.{k}", "a builtin scenario takes overrides, not a "
                                               "full definition; drop scenario.builtin or this key")
        fn = BUILTIN_SCENARIOS[builtin]
        kw = _builtin_overrides(ck, scen, fn, builtin)
        kw.update(_common(ck, scen, None))
        per_robot = kw.pop("_robots", None)
        if builtin in RANDOM_TEAMS:
            if sweep.robots is not None:
                kw["n"] = int(rng.integers(sweep.robots[0], sweep.robots[1] + 1))
            elif "n" not in kw:
                raise ck.fail("scenario.n", "missing key (or give sweep.robots)")
            if "seed" not in kw:
                kw["seed"] = seed
            if "name" not in kw:
                kw["name"] = f"{builtin}_{kw['n']}_{instance}"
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
            base = replaced(ck, base, faults=tuple(faults))
    else:
        kw = _full_scenario(ck, scen)
        kw.update(_common(ck, scen, list(kw["initial"])))
        per_robot = kw.pop("_robots", None)
        if per_robot is not None and "robot" not in kw:
            robots = list(kw["initial"])
            kw["robot"] = {r: per_robot.get(r, per_robot[next(iter(per_robot))])
                           for r in robots}
        robots = list(kw["initial"])
        if "faults" in scen:
            kw["faults"] = tuple(_build_faults(ck, scen["faults"], "scenario.faults", robots))
        kw.setdefault("name", "scenario")
        try:
            base = Scenario(**kw)
        except QPFormationError as exc:
            raise ck.fail("scenario", str(exc)) from None
    if per_robot is not None:
        base = _per_robot(ck, base, per_robot, "robot" in scen)
    if "world" in scen:
        base = _world(ck, scen["world"], base)
    changes = randomise(ck, base, sweep, rng)
    initial = changes.get("initial", base.initial)
    cons = list(base.constraints)
    if sweep.world is not None:
        nav = random_world(ck, base, initial, sweep.world, rng, instance)
        changes["world"] = nav
        if sweep.world.keep_out is not None:
            band = sweep.world.keep_out
            cons += [ObstacleConstraint(r, c, rad, rad + band)
                     for r in base.robots for c, rad in nav.world.obstacles]
    if "collisions" in scen:
        cons += collision_pairs(ck, scen["collisions"], base.robots, initial)
    if len(cons) != len(base.constraints):
        changes["constraints"] = ConstraintGraph(tuple(cons))
    # drawn last, so that a sweep without them draws everything else as before
    if sweep.models is not None:
        changes["robot"] = _drawn_models(ck, base, sweep, rng)
    if sweep.headings == "random":
        changes["headings"] = {r: float(h) for r, h in
                               zip(base.robots, rng.uniform(-np.pi, np.pi, base.network.n))}
    return replaced(ck, base, **changes) if changes else base


def replaced(ck: Checker, scen: Scenario, **changes: Any) -> Scenario:
    try:
        return scen.replace(**changes)
    except QPFormationError as exc:
        raise ck.fail("scenario", str(exc)) from None


