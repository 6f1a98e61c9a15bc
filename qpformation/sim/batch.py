"""Many independent scenarios simulated as one team, each with its lone run's result.

The control laws are decentralised and vectorised over robots, so scenarios that
share a control period, a robot model and a kind of sensing can be stepped together:
their networks are joined into one (:meth:`~qpformation.Network.union`, the disjoint
union: team ``j``'s robots and edges take their own block of rows and columns), one
controller step and one model step serve them all, and the recording is split back
into one :class:`~qpformation.SimResult` per scenario. Every result equals
``simulate(scenario, controller, seed=seed)``: the same modes, statuses, positions,
commands and metadata, bit for bit (see :func:`simulate_batch` for what is and is not
guaranteed, and why).

Scenarios are processed in chunks (``batch_size`` scenarios, or by default as many as
fit in :data:`MEMORY_BUDGET` bytes of recording), so memory stays bounded however
many there are; :func:`simulate_batch_iter` hands each result over as its chunk
finishes, for sweeps whose results do not all fit in memory at once.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..controllers.base import Controller
from ..errors import BatchError, InvalidInputError, InvalidTypeError
from ..model.mixed import MixedTeam
from ..model.network import Network
from ..model.scenario import Scenario
from ..model.sensing import PerfectSensing, Sensing
from ..model.views import Views
from .result import SimResult
from .run import make_result, progress_bar, scenario_sensor
from .sensors import join_sensors, make_sensor
from .stepper import FaultPlan, Record, step_loop

__all__ = ["INFO_BYTES", "MEMORY_BUDGET", "chunk_bytes", "concat_views", "simulate_batch",
           "simulate_batch_iter"]

FloatArray = NDArray[np.float64]

#: Bytes of recording one chunk may take, splitting included, when ``batch_size`` is
#: not given (512 MiB; the peak is about the recording, :func:`chunk_bytes`).
MEMORY_BUDGET = 512 * 2**20
#: Bytes per robot and step allowed for the controller's ``info`` arrays in the
#: estimate of :func:`chunk_bytes` (the QP filter's take 13).
INFO_BYTES = 16


@dataclass(frozen=True)
class _Item:
    """One scenario of the call: its place in the input, the scenario, its seed."""

    index: int
    scenario: Scenario
    seed: int


def chunk_bytes(scenario: Scenario, samples: int | None = None) -> int:
    """Estimated peak memory [bytes] of one scenario's share of a chunk.

    The recording of ``samples`` (default ``scenario.steps + 1``) samples of every
    per-robot array (positions, commands, velocities, modes, ``α``, speed factors,
    states, inputs, limits, and :data:`INFO_BYTES` for the controller's facts) and of
    the constraint values, once: the chunk's arrays are split into the results array
    by array, each freed once split, so the peak is the recording and one array's
    pieces.

    Parameters
    ----------
    scenario : Scenario
    samples : int, optional
        Samples recorded (a chunk records as many as its longest scenario).
    """
    T = scenario.steps + 1 if samples is None else int(samples)
    s = len(scenario.robot.state_names)
    k = len(scenario.robot.input_names)
    per_robot = 3 * 16 + 1 + 8 + 8 + 8 * s + 8 * k + 1 + INFO_BYTES
    net = scenario.network
    return T * (net.n * per_robot + net.m * 8)


def _sensing_key(scenario: Scenario) -> tuple[str, Any]:
    """How a scenario's views are made in a batch.

    ``("shared", model)``: the model's views do not depend on the seed and each robot's
    depend only on its own rows (perfect sensing; :class:`~qpformation.Sensing`
    without noise, latency or loss), so one sensor made on the union serves every
    scenario of the batch with that model. ``("own", None)``: each scenario runs its
    own sensor, seeded with its own seed, and the views are concatenated.
    """
    model = scenario.sensing if scenario.sensing is not None else PerfectSensing()
    if type(model) is PerfectSensing or (type(model) is Sensing and model.exact):
        return ("shared", model)
    return ("own", None)


def _same_group(a: Scenario, b: Scenario) -> bool:
    """Whether two scenarios can share a batch (control period, robot model, sensing).

    Mixed teams share one with each other whatever their models: the batch steps
    them as one :class:`~qpformation.MixedTeam` of every robot's own model.
    """
    same_model = ((type(a.robot) is type(b.robot) and a.robot == b.robot)
                  or (isinstance(a.robot, MixedTeam) and isinstance(b.robot, MixedTeam)))
    return a.dt == b.dt and same_model and _sensing_key(a) == _sensing_key(b)


def _check(scenarios: Any, controller: Any, seeds: Any, batch_size: Any) -> list[_Item]:
    if isinstance(scenarios, Scenario):
        raise InvalidTypeError("simulate_batch: scenarios must be a sequence of Scenario, "
                               "got one Scenario (use simulate() for a single run)")
    if isinstance(scenarios, (str, bytes)) or not hasattr(scenarios, "__iter__"):
        raise InvalidTypeError("simulate_batch: scenarios must be a sequence of Scenario, "
                               f"got {type(scenarios).__name__}")
    scs = list(scenarios)
    if not scs:
        raise InvalidInputError("simulate_batch: scenarios is empty; give at least one "
                                "Scenario")
    for j, sc in enumerate(scs):
        if not isinstance(sc, Scenario):
            raise InvalidTypeError(f"simulate_batch: scenarios[{j}] is a "
                                   f"{type(sc).__name__}, not a Scenario")
    if not isinstance(controller, Controller):
        raise InvalidTypeError(f"simulate_batch: controller must follow the Controller "
                               f"protocol (reset, compute), got {controller!r}")
    if seeds is None:
        seed_list = [0] * len(scs)
    else:
        if isinstance(seeds, (str, bytes)) or not hasattr(seeds, "__len__"):
            raise InvalidTypeError("simulate_batch: seeds must be a sequence of integers, "
                                   f"one per scenario, got {type(seeds).__name__}")
        seed_list = list(seeds)
        if len(seed_list) != len(scs):
            raise InvalidInputError(f"simulate_batch: seeds has {len(seed_list)} entries "
                                    f"for {len(scs)} scenarios; give one seed per scenario")
        for j, s in enumerate(seed_list):
            if isinstance(s, (bool, np.bool_)) or not isinstance(s, (int, np.integer)):
                raise InvalidTypeError(f"simulate_batch: seeds[{j}] must be an integer, "
                                       f"got {s!r}")
    if batch_size is not None:
        if isinstance(batch_size, (bool, np.bool_)) or not isinstance(
                batch_size, (int, np.integer)):
            raise InvalidTypeError(f"simulate_batch: batch_size must be a positive integer "
                                   f"or None, got {batch_size!r}")
        if batch_size <= 0:
            raise InvalidInputError(f"simulate_batch: batch_size must be a positive integer "
                                    f"or None, got {batch_size!r}")
    return [_Item(j, sc, int(s)) for j, (sc, s) in enumerate(zip(scs, seed_list))]


def _groups(items: list[_Item]) -> list[list[_Item]]:
    """Items that can share a batch, in the order of their first appearance."""
    groups: list[list[_Item]] = []
    for it in items:
        for g in groups:
            if _same_group(g[0].scenario, it.scenario):
                g.append(it)
                break
        else:
            groups.append([it])
    return groups


def _chunks(group: list[_Item], batch_size: int | None, budget: int) -> list[list[_Item]]:
    """A group cut into chunks, longest scenarios first (so that a chunk's are alike)."""
    ordered = sorted(group, key=lambda it: -it.scenario.steps)
    if batch_size is not None:
        return [ordered[i:i + batch_size] for i in range(0, len(ordered), batch_size)]
    chunks: list[list[_Item]] = []
    current: list[_Item] = []
    used = 0
    samples = 0
    for it in ordered:
        if not current:
            samples = it.scenario.steps + 1
        size = chunk_bytes(it.scenario, samples)
        if current and used + size > budget:
            chunks.append(current)
            current, used, samples = [], 0, it.scenario.steps + 1
            size = chunk_bytes(it.scenario, samples)
        current.append(it)
        used += size
    if current:
        chunks.append(current)
    return chunks


def concat_views(parts: Sequence[Views], labels: Sequence[int], t: float | None = None
                 ) -> Views:
    """The views of several teams as those of their union (field by field).

    Array fields are concatenated along their first axis (per-robot fields: team by
    team, as the union's rows; per-edge fields: as its columns); other fields (the
    time) must be equal, unless ``t`` [s] is given, which is then the union's time;
    a field that is None in one team must be None in all. ``labels`` name the teams
    in errors (their indices in the call's scenarios).
    """
    cls = type(parts[0])
    kw: dict[str, Any] = {}
    for f in fields(cls):
        if not f.init:
            continue
        if f.name == "t" and t is not None:
            kw["t"] = float(t)
            continue
        values = [getattr(p, f.name) for p in parts]
        nones = [v is None for v in values]
        if all(nones):
            kw[f.name] = None
        elif any(nones):
            j = labels[nones.index(True)]
            k = labels[nones.index(False)]
            raise BatchError(f"simulate_batch: the sensor of scenarios[{j}] gives no "
                             f"Views.{f.name} while that of scenarios[{k}] gives one; their "
                             "views cannot be joined")
        elif isinstance(values[0], np.ndarray):
            kw[f.name] = np.concatenate(values, axis=0)
        else:
            for j, value in enumerate(values[1:], 1):
                if value != values[0]:
                    raise BatchError(f"simulate_batch: Views.{f.name} differs between "
                                     f"scenarios[{labels[0]}] ({values[0]!r}) and "
                                     f"scenarios[{labels[j]}] ({value!r})")
            kw[f.name] = values[0]
    return cls(**kw)


class _ConcatSensor:
    """Every scenario's own sensor, each on its own rows; their views concatenated."""

    def __init__(self, sensors: list[Any], rows: list[tuple[int, int]], labels: list[int]):
        self.sensors = sensors
        self.rows = rows
        self.labels = labels

    def observe(self, t: float, positions: FloatArray) -> Views:
        """The union's views at ``t`` [s] from the true positions (N, 2) [m]."""
        return concat_views([s.observe(t, positions[a:b])
                              for s, (a, b) in zip(self.sensors, self.rows)], self.labels)


def _renamed(fault: Any, robot: str) -> Any:
    """A copy of a (frozen) fault that names ``robot``."""
    out = copy.copy(fault)
    object.__setattr__(out, "robot", robot)
    return out


def _split(arrays: dict[str, Any], name: str, parts: list[tuple[int, slice, slice]]
           ) -> list[Any]:
    """Each team's copy of one recorded array: its samples, its rows or edges."""
    arr = arrays.pop(name)
    if name == "t":
        return [arr[:T].copy() for T, _, _ in parts]
    if name == "ctime":
        return [arr[:T] / len(parts) for T, _, _ in parts]
    if name == "gvals":
        return [arr[:T, es].copy() for T, _, es in parts]
    return [arr[:T, rs].copy() for T, rs, _ in parts]


def _split_info(info: dict[str, NDArray[Any]], parts: list[tuple[int, slice, slice]],
                n: int, m: int) -> list[dict[str, NDArray[Any]]]:
    out: list[dict[str, NDArray[Any]]] = [{} for _ in parts]
    for key in list(info):
        arr = info.pop(key)
        if arr.ndim >= 2 and arr.shape[1] == n:
            pieces = [arr[:T, rs].copy() for T, rs, _ in parts]
        elif arr.ndim >= 2 and arr.shape[1] == m:
            pieces = [arr[:T, es].copy() for T, _, es in parts]
        else:
            raise BatchError(f"simulate_batch: the controller's info[{key!r}] has shape "
                             f"{arr.shape[1:]} per step, neither one per robot ({n}) nor "
                             "one per constraint edge: it cannot be split by scenario")
        for d, p in zip(out, pieces):
            d[key] = p
    return out


def _run_chunk(chunk: list[_Item], controller: Controller, bar: Any
               ) -> list[tuple[int, SimResult]]:
    """Step one chunk as one team and split it back into its scenarios' results."""
    t_setup = time.perf_counter()
    scs = [it.scenario for it in chunk]
    first = scs[0]
    dt, model = first.dt, first.robot
    nets = [sc.network for sc in scs]
    net = Network.union(nets, [str(it.index) for it in chunk])
    if isinstance(model, MixedTeam):
        model = MixedTeam.concat([(sc.robot, sc.network.n) for sc in scs], net.robots)
    ns = [p.n for p in nets]
    ms = [p.m for p in nets]
    row0 = np.concatenate([[0], np.cumsum(ns)]).astype(int)
    edge0 = np.concatenate([[0], np.cumsum(ms)]).astype(int)
    own = [scenario_sensor(it.scenario, it.seed) for it in chunk]
    kind, shared = _sensing_key(first)
    if kind == "shared":
        faults = tuple(_renamed(f, f"{it.index}/{f.robot}")
                       for it in chunk for f in it.scenario.faults)
        sensor: Any = make_sensor(shared, net, dt, 0, faults)
    else:
        sensor = join_sensors(own, row0[:-1].tolist()) or _ConcatSensor(
            own, [(int(row0[j]), int(row0[j + 1])) for j in range(len(chunk))],
            [it.index for it in chunk])
    # record what the controller saw where the scenario's own sensor is exact
    exact = np.repeat(np.array([bool(getattr(s, "exact", False)) for s in own], dtype=bool),
                      ms)
    controller.reset(net, dt)
    if isinstance(model, MixedTeam):
        state = model.initial_state(np.concatenate([sc.initial_positions() for sc in scs]),
                                    np.concatenate([sc.initial_headings() for sc in scs]))
    else:
        state = np.concatenate([model.initial_state(sc.initial_positions(),
                                                    sc.initial_headings()) for sc in scs])
    plan = FaultPlan([(f, int(row0[j]) + sc.network.index(f.robot))
                       for j, sc in enumerate(scs) for f in sc.faults], dt)
    steps = max(sc.steps for sc in scs)
    t_loop = time.perf_counter()
    rec = step_loop(net, model, sensor, controller, state, dt, steps, plan, exact, bar)
    t_done = time.perf_counter()
    del sensor, own
    n, m = net.n, net.m
    parts = [(sc.steps + 1, slice(int(row0[j]), int(row0[j + 1])),
              slice(int(edge0[j]), int(edge0[j + 1]))) for j, sc in enumerate(scs)]
    arrays = {f.name: getattr(rec, f.name) for f in fields(rec)}
    info = arrays.pop("info")
    spent = arrays.pop("spent")
    del rec
    split = {name: _split(arrays, name, parts) for name in list(arrays)}
    infos = _split_info(info, parts, n, m)
    B = len(chunk)
    timing = {"setup": (t_loop - t_setup) / B, "loop": (t_done - t_loop) / B, "batch": B,
              **{phase: took / B for phase, took in spent.items()}}
    out = []
    for j, (it, sc) in enumerate(zip(chunk, scs)):
        last = sc.steps
        piece = {name: split[name][j] for name in split}
        if model is not first.robot:           # a mixed chunk: the team's own columns
            for name, names, mine in (("states", model.state_names, sc.robot.state_names),
                                      ("inputs", model.input_names, sc.robot.input_names)):
                piece[name] = piece[name][..., [names.index(c) for c in mine]]
        # the lone run neither moves nor applies faults after its last sample
        piece["velocities"][last] = 0.0
        piece["inputs"][last] = 0.0
        piece["limited"][last] = False
        piece["factor"][last] = 1.0
        r = Record(info=infos[j], **piece)
        out.append((it.index, make_result(sc, controller, it.seed, r, dict(timing))))
    return out


def _run_chunk_apart(chunk: list[_Item], controller: Controller, bar: Any
                     ) -> list[tuple[int, SimResult]]:
    """:func:`_run_chunk`; a failing chunk of mixed durations is run duration by duration.

    Scenarios that have ended keep being stepped with the others (their results
    are cut at their own end), so an error raised on their rows after their end,
    where their lone run no longer computes, must not fail them: the chunk is then
    run again as chunks of one duration each, where only running scenarios compute.
    """
    try:
        return _run_chunk(chunk, controller, bar)
    except Exception:
        durations = sorted({it.scenario.steps for it in chunk}, reverse=True)
        if len(durations) == 1:
            raise
        out: list[tuple[int, SimResult]] = []
        for steps in durations:
            out += _run_chunk([it for it in chunk if it.scenario.steps == steps],
                              controller, bar)
        return out


@v.checked_arguments
def simulate_batch_iter(scenarios: Sequence[Scenario], controller: Controller, *,
                        seeds: Sequence[int] | None = None, progress: bool = False,
                        batch_size: int | None = None, memory_budget: int = MEMORY_BUDGET
                        ) -> Iterator[tuple[int, SimResult]]:
    """Run every scenario like :func:`simulate_batch`; yield each result as its chunk ends.

    Parameters
    ----------
    scenarios, controller, seeds, progress, batch_size
        As :func:`simulate_batch`.
    memory_budget : int
        Bytes of recording a chunk may take when ``batch_size`` is None
        (estimated by :func:`chunk_bytes`; default :data:`MEMORY_BUDGET`).

    Yields
    ------
    index : int
        Position of the scenario in ``scenarios``.
    result : SimResult
        Its result, equal to ``simulate(scenarios[index], controller,
        seed=seeds[index])``. Results come chunk by chunk (a chunk's scenarios share a
        control period, robot model and sensing kind), not in input order; at most one
        chunk's recording is held at a time, so memory is bounded by the budget plus
        the results the caller keeps.

    Raises
    ------
    QPFormationError
        As :func:`simulate_batch`, on bad input, before any scenario runs.

    Examples
    --------
    >>> import qpformation as qf
    >>> scenarios = [qf.scenarios.random_tree(4, seed=k, duration=1.0) for k in range(3)]
    >>> for k, result in qf.simulate_batch_iter(scenarios, qf.ClosedFormSwitching()):
    ...     print(k, result.positions.shape)
    0 (21, 4, 2)
    1 (21, 4, 2)
    2 (21, 4, 2)
    """
    items = _check(scenarios, controller, seeds, batch_size)
    v.flag(progress, "simulate_batch: progress")
    if isinstance(memory_budget, bool) or not isinstance(memory_budget, (int, np.integer)) \
            or memory_budget <= 0:
        raise InvalidInputError(f"simulate_batch: memory_budget must be a positive number "
                                f"of bytes, got {memory_budget!r}")
    chunks = [c for g in _groups(items) for c in _chunks(g, batch_size, int(memory_budget))]
    return _iterate(chunks, controller, progress)


def _iterate(chunks: list[list[_Item]], controller: Controller, progress: bool
             ) -> Iterator[tuple[int, SimResult]]:
    bar = None
    if progress:
        bar = progress_bar(controller, sum(max(it.scenario.steps for it in c) + 1
                                            for c in chunks))
    try:
        for chunk in chunks:
            yield from _run_chunk_apart(chunk, controller, bar)
    finally:
        if bar is not None:
            bar.close()


@v.checked_arguments
def simulate_batch(scenarios: Sequence[Scenario], controller: Controller, *,
                   seeds: Sequence[int] | None = None, progress: bool = False,
                   batch_size: int | None = None) -> list[SimResult]:
    """Run many independent scenarios as one team; one result per scenario.

    Scenarios that share a control period ``dt``, an (equal) robot model and a kind
    of sensing are stepped together: their networks are joined into their disjoint
    union (:meth:`~qpformation.Network.union`), each step runs every scenario's
    sensor on its own robots (one sensor on the union when the sensing does not
    depend on the seed: perfect sensing, or :class:`~qpformation.Sensing` without
    noise, latency or loss), one ``controller.compute`` on the union, one model step,
    and the recording is split back per scenario. Scenarios that differ in one of
    those three are run in separate groups. They may differ in everything else: team
    size, graphs, constraints, faults, initial positions, goals, durations and seeds.

    Parameters
    ----------
    scenarios : sequence of Scenario
        The runs (the same scenario may appear more than once, e.g. with other seeds).
    controller : Controller
        One controller for every run; it is ``reset`` on each chunk's union network.
    seeds : sequence of int, optional
        Sensing seed of each scenario (default 0 for all, as :func:`simulate`).
    progress : bool
        Show a progress bar (tqdm) over the chunks' steps.
    batch_size : int, optional
        Scenarios per chunk. Default: as many as fit in :data:`MEMORY_BUDGET`
        (512 MiB) of recording, estimated by :func:`chunk_bytes`.

    Returns
    -------
    list of SimResult
        In the order of ``scenarios``. Result ``j`` equals
        ``simulate(scenarios[j], controller, seed=seeds[j])``; ``meta`` too, except
        ``meta["timing"]``, which holds the chunk's set-up and loop wall times [s]
        and the loop's phases (``"sensing"``, ``"control"``, ``"stepper"``, as
        :func:`~qpformation.simulate`) divided by its number of scenarios
        (``"batch"``), and ``control_time``, the
        union's controller time per step [s] divided likewise. The list holds every
        trajectory: for sweeps too large for that, use :func:`simulate_batch_iter`.

    Raises
    ------
    InvalidInputError
        ``scenarios`` empty, ``seeds`` not one per scenario, ``batch_size`` not
        positive (the message names the argument).
    InvalidTypeError
        An element of ``scenarios`` that is not a :class:`~qpformation.Scenario` (the
        message gives its index), a ``controller`` that does not follow the protocol,
        a seed that is not an integer.
    BatchError
        Scenarios whose networks or views cannot be joined, or controller facts
        (``info``) that are neither per robot nor per edge.

    Notes
    -----
    **Why the results are equal.** Every per-robot and per-edge quantity the
    controllers, the sensors and the robot models compute is elementwise over rows,
    or a reduction over one robot's own edges in edge order (``bincount``,
    ``maximum.at``), and the union keeps each team's rows and edges contiguous and in
    order; each scenario's noise, latency and losses come from its own sensor and
    seed. Floating-point results are then the same bit for bit: the tests check
    exact equality of positions, commands, modes, ``α``, ``g``, speed factors,
    inputs and the QP filter's statuses for the closed-form law and the ``exact``
    filter, with faults, noise, latency and loss.

    **Where bit equality is not promised.** (1) Wall-clock quantities:
    ``control_time``, ``meta["timing"]`` and the filter's ``info["solve_time"]``.
    (2) A choice a controller makes for the whole team, not per robot, can differ
    between the union and a lone team: the ``exact`` filter pads every robot's
    rows to the widest robot's, solves a step with many QP robots split by row
    width (:data:`qpformation.qp.exact.SPLIT_MIN`), and runs its relaxation ladder
    on the subset left infeasible. Each gives the same bits per robot (the same
    rows reach the same elementwise solver, padding rows never become a
    candidate), which the tests check with unions past the split threshold and
    with relaxed robots; a new whole-team shortcut in a controller must keep that.
    (3) Backends with state per robot
    (``osqp``: one solver object per robot, keyed by its row, warm-started from
    its previous solve) match because each robot keeps its own object for the
    chunk: the union is built once per chunk and never rebuilt mid-run, and
    ``reset`` on the union gives every robot a fresh object, as a lone run's
    ``reset`` does. A controller reused for a lone run on the *same* network is not
    reset (its warm starts carry over), so compare against fresh controllers.
    Transcendental functions (``sin``, ``cos`` of the unicycle and car models) are
    elementwise too; numpy's vectorised loops give the same result whatever the
    array length on the machines tested.

    **Durations.** A chunk runs as long as its longest scenario; a shorter one keeps
    being stepped (its rows are independent of the others) and its result is cut
    at its own end, with the last sample's velocity, inputs, limits and speed factor
    as its lone run leaves them. Should the controller raise on a chunk of mixed
    durations, the chunk is run again duration by duration, so that an error past a
    scenario's end cannot fail it. Chunks are formed longest first to keep the
    durations within a chunk alike.

    Examples
    --------
    >>> import qpformation as qf
    >>> scenarios = [qf.scenarios.random_tree(5, seed=k, duration=2.0) for k in range(3)]
    >>> results = qf.simulate_batch(scenarios, qf.QPSafetyFilter(safety="sampled"))
    >>> [r.positions.shape for r in results]
    [(41, 5, 2), (41, 5, 2), (41, 5, 2)]
    """
    results = dict(simulate_batch_iter(scenarios, controller, seeds=seeds, progress=progress,
                                       batch_size=batch_size))
    return [results[j] for j in range(len(results))]
