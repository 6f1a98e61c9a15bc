"""A scenario compiled to arrays: robots as rows, constraint edges as columns."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import (
    BatchError,
    InvalidInputError,
    InvalidTypeError,
)
from .constraints import Constraint, RangeConstraint, range_evaluate
from .graphs import ConstraintGraph, FormationGraph
from .mixed import per_robot
from .robots import Kinematics, SingleIntegrator, kinematics_of

__all__ = ["Network"]


FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@v.checked_arguments
@dataclass(frozen=True, eq=False)
class Network:
    """The scenario compiled to arrays (rows = robots in ``robots`` order).

    Attributes
    ----------
    robots : tuple of str
        Robot names in row order.
    lead : int
        Row of the lead robot (in a union of teams, :meth:`union`: the first team's
        lead; ``is_lead`` marks them all).
    leader : ndarray of int (n,)
        Row of each robot's leader (the lead's own row for the lead).
    is_lead : ndarray of bool (n,)
        Which rows are leads (one per team).
    offset : ndarray (n, 2)
        Set-point offset from the leader [m] (zero for the lead).
    goal : ndarray (2,) or (L, 2)
        The lead's goal [m]; in a union of ``L > 1`` teams, one row per lead in row
        order, so that ``goal`` is what ``is_lead`` selects
        (``positions[is_lead] - goal``).
    source, target : ndarray of int (m,)
        Rows of each constraint edge's source and target.
    delta : ndarray (m,)
        Thresholds ``δ`` of the constraint edges.
    constraints : tuple of Constraint
        The edges themselves, in column order.
    max_speed : float
        The largest speed limit of the robots [m/s].
    models : tuple of str (n,)
        Each robot's model class name (``"SingleIntegrator"``, ``"Unicycle"``, ...).
    max_speeds : ndarray (n,)
        Each robot's speed limit [m/s].
    kinematics : tuple of Kinematics or None (n,)
        How each robot's reference point moves within a step
        (:class:`~qpformation.model.robots.Kinematics`; None for a model that does not
        say).
    curvature : ndarray (m,)
        Each edge's :attr:`~qpformation.Constraint.curvature_bound` ``L``
        (NaN where unknown).
    navigation : tuple of NavigationFunction or None
        One per lead, in row order: the lead's navigation function in a sphere world
        (``Scenario(world=...)``), None for the quadratic potential of free space.
    collisions : Collisions or None
        Every pair of robots kept apart (:class:`~qpformation.Collisions`), None if
        the scenario asks for none; a :meth:`union` of networks that have one is
        refused (their robots share no world).

    Notes
    -----
    Each field's ``metadata["union"]`` says how :meth:`union` joins it across teams
    (see :data:`UNION_RULES`); a field without one is joined by what it holds
    (arrays of numbers or flags with one row per robot or per edge: concatenated;
    numbers and strings: equal in every team), and an integer array without one is
    refused, since it may hold rows that need offsets.

    Examples
    --------
    >>> import qpformation as qf
    >>> net = qf.scenarios.paper_line().network
    >>> net.robots, net.n, net.m, net.leader.tolist(), net.source.tolist(), net.target.tolist()
    (('R1', 'R2', 'R3'), 3, 2, [0, 0, 1], [1, 2], [0, 1])
    """

    robots: tuple[str, ...] = field(metadata={"union": "names"})
    lead: int = field(metadata={"union": "first_lead"})
    leader: IntArray = field(metadata={"union": "robot_rows"})
    is_lead: NDArray[np.bool_] = field(metadata={"union": "concat"})
    offset: FloatArray = field(metadata={"union": "concat"})
    goal: FloatArray = field(metadata={"union": "goals"})
    source: IntArray = field(metadata={"union": "robot_rows"})
    target: IntArray = field(metadata={"union": "robot_rows"})
    delta: FloatArray = field(metadata={"union": "concat"})
    constraints: tuple[Constraint, ...] = field(metadata={"union": "concat"})
    max_speed: float = field(metadata={"union": "max"})
    _range_rows: IntArray = field(repr=False, metadata={"union": "edge_rows"})
    _range_r2: FloatArray = field(repr=False, metadata={"union": "concat"})
    _other: tuple[tuple[type[Constraint], IntArray, tuple[Constraint, ...]], ...] = field(
        repr=False, metadata={"union": "edge_groups"})
    _index: dict[str, int] = field(repr=False, default_factory=dict,
                                   metadata={"union": "index"})
    models: tuple[str, ...] = field(default=(), metadata={"union": "concat"})
    max_speeds: FloatArray = field(default_factory=lambda: np.zeros(0),
                                   metadata={"union": "concat"})
    kinematics: tuple[Kinematics | None, ...] = field(default=(), metadata={"union": "concat"})
    curvature: FloatArray = field(default_factory=lambda: np.zeros(0),
                                  metadata={"union": "concat"})
    navigation: tuple[Any, ...] = field(default=(None,), metadata={"union": "concat"})
    collisions: Any = field(default=None, metadata={"union": "alone"})

    @property
    def n(self) -> int:
        """Number of robots."""
        return len(self.robots)

    @property
    def m(self) -> int:
        """Number of constraint edges."""
        return len(self.constraints)

    @property
    def model(self) -> str:
        """The robots' model class name, or ``"MixedTeam"`` where they differ."""
        kinds = set(self.models)
        return kinds.pop() if len(kinds) == 1 else "MixedTeam"

    @property
    def leads(self) -> IntArray:
        """Rows of the lead robots (one per team; one unless a :meth:`union`)."""
        return np.flatnonzero(self.is_lead)

    def teams(self) -> tuple[tuple[IntArray, IntArray], ...]:
        """Each team's robot rows and edge columns, in ascending order; teams by lead row.

        A team is a lead and every robot that follows it, directly or through other
        robots; an edge belongs to the team of its two robots. One team, every row
        and edge, unless the network is a :meth:`union` of several (or if its leader
        links or edges do not split it into teams of one lead each).
        """
        every = ((np.arange(self.n, dtype=np.intp), np.arange(self.m, dtype=np.intp)),)
        leads = self.leads
        if len(leads) <= 1:
            return every
        root = np.asarray(self.leader, dtype=np.intp)
        for _ in range(max(self.n, 1).bit_length() + 1):    # pointer jumping to the lead
            root = root[root]
        if not (np.array_equal(root[root], root) and np.array_equal(np.unique(root), leads)
                and np.array_equal(root[self.source], root[self.target])):
            return every
        team_of_edge = root[self.target]
        return tuple((np.flatnonzero(root == k), np.flatnonzero(team_of_edge == k))
                     for k in leads)

    @property
    def range_radius(self) -> FloatArray:
        """Radius ``r`` [m] of each range edge (m,), NaN for the other constraints."""
        r = np.full(self.m, np.nan)
        r[self._range_rows] = np.sqrt(self._range_r2)
        return r

    def __contains__(self, robot: object) -> bool:
        """Whether ``robot`` names a robot of the network."""
        return robot in self._index

    def index(self, robot: str) -> int:
        """Row of ``robot``."""
        try:
            return self._index[robot]
        except KeyError:
            raise InvalidInputError(
                f"unknown robot {robot!r}; robots are {list(self.robots)}") from None

    @classmethod
    def compile(cls, robots: Sequence[str],
                formation: FormationGraph | Sequence[FormationGraph],
                constraints: ConstraintGraph, robot: Any = 0.2,
                navigation: Any = None, collisions: Any = None) -> Network:
        """Compile validated graphs into arrays.

        ``formation``: one formation tree, or several (one team each, its own lead and
        goal; ``goal`` is then (L, 2) in the leads' row order); ``robot``: the robot
        model (a :class:`~qpformation.MixedTeam` for one per robot), or a speed limit
        [m/s] for point robots; ``navigation``: the lead's
        :class:`~qpformation.NavigationFunction` (None: quadratic potential);
        ``collisions``: a :class:`~qpformation.Collisions` (None: none).
        """
        if isinstance(robot, (int, float)) and not isinstance(robot, bool):
            robot = SingleIntegrator(float(robot))
        each = per_robot(robot, len(robots))
        idx = {r: k for k, r in enumerate(robots)}
        n = len(robots)
        leader = np.arange(n)
        offset = np.zeros((n, 2))
        trees = (formation,) if isinstance(formation, FormationGraph) else tuple(formation)
        is_lead = np.zeros(n, dtype=bool)
        goals = np.zeros((n, 2))
        for tree in trees:
            for a, b, off in tree.edges:
                leader[idx[b]] = idx[a]
                offset[idx[b]] = off
            is_lead[idx[tree.lead]] = True
            goals[idx[tree.lead]] = tree.goal
        lead_rows = np.flatnonzero(is_lead)
        goal = goals[lead_rows[0]].copy() if len(lead_rows) == 1 else goals[lead_rows]
        cs = tuple(constraints)
        src = np.array([idx[c.source] for c in cs], dtype=np.intp)
        tgt = np.array([idx[c.target] for c in cs], dtype=np.intp)
        delta = np.array([c.delta for c in cs], dtype=float)
        range_rows = np.array([e for e, c in enumerate(cs) if type(c) is RangeConstraint],
                              dtype=np.intp)
        r2 = np.array([cs[e].radius**2 for e in range_rows], dtype=float)  # type: ignore[attr-defined]
        groups: dict[type[Constraint], list[int]] = {}
        for e, c in enumerate(cs):
            if type(c) is not RangeConstraint:
                groups.setdefault(type(c), []).append(e)
        other = tuple((t, np.array(rows, dtype=np.intp), tuple(cs[e] for e in rows))
                      for t, rows in groups.items())
        return cls(tuple(robots), int(lead_rows[0]), leader, is_lead, offset,
                   goal, src, tgt, delta, cs,
                   float(robot.max_speed), range_rows, r2, other, idx,
                   models=tuple(type(m).__name__ for m in each),
                   max_speeds=np.array([float(m.max_speed) for m in each], dtype=float),
                   kinematics=tuple(kinematics_of(m) for m in each),
                   curvature=np.array([np.nan if c.curvature_bound is None
                                       else c.curvature_bound for c in cs], dtype=float),
                   navigation=(navigation,) * len(lead_rows), collisions=collisions)

    @classmethod
    def union(cls, parts: Sequence[Network], prefixes: Sequence[str] | None = None
              ) -> Network:
        """The disjoint union of several teams: one network, rows and edges stacked.

        Team ``j``'s robots take rows ``R_j .. R_j + n_j`` and its edges columns
        ``E_j .. E_j + m_j``, in order (``R_j``, ``E_j``: the robots and edges of the
        teams before it). Row indices (``leader``, ``source``, ``target``) are
        shifted by ``R_j`` and edge indices by ``E_j``, so every per-robot and
        per-edge computation on the union gives, on a team's rows, what it gives
        on that team alone.

        Parameters
        ----------
        parts : sequence of Network
            The teams (at least one); ``max_speed`` [m/s] is their largest.
        prefixes : sequence of str, optional
            A label per team; robot ``r`` of team ``j`` is named ``f"{prefixes[j]}/{r}"``
            (default: ``j``), so that names stay unique.

        Returns
        -------
        Network
            ``goal`` is (2,) for one lead, else (L, 2) (one row per lead).

        Raises
        ------
        BatchError
            No team, prefixes of the wrong length, teams that differ in a field that
            must be equal, or a field the union cannot join; the
            message names the field.
        """
        parts = list(parts)
        if not parts:
            raise BatchError("Network.union: no network given")
        for j, p in enumerate(parts):
            if not isinstance(p, Network):
                raise InvalidTypeError(f"Network.union: part {j} is a {type(p).__name__}, "
                                       "not a Network")
        if prefixes is None:
            prefixes = [str(j) for j in range(len(parts))]
        prefixes = list(prefixes)
        if len(prefixes) != len(parts):
            raise BatchError(f"Network.union: {len(prefixes)} prefixes for "
                             f"{len(parts)} networks")
        ns = np.array([p.n for p in parts], dtype=np.intp)
        ms = np.array([p.m for p in parts], dtype=np.intp)
        row0 = np.concatenate([[0], np.cumsum(ns)[:-1]]).astype(np.intp)
        edge0 = np.concatenate([[0], np.cumsum(ms)[:-1]]).astype(np.intp)
        kw: dict[str, Any] = {}
        names: tuple[str, ...] = ()
        for f in fields(cls):
            values = [getattr(p, f.name) for p in parts]
            rule = f.metadata.get("union") or _infer_rule(f.name, values, ns, ms)
            if rule == "names":
                names = tuple(f"{pre}/{r}" for pre, val in zip(prefixes, values) for r in val)
                kw[f.name] = names
            elif rule == "first_lead":
                kw[f.name] = int(values[0])
            elif rule == "robot_rows":
                kw[f.name] = np.concatenate([np.asarray(val, dtype=np.intp) + o
                                             for val, o in zip(values, row0)])
            elif rule == "edge_rows":
                kw[f.name] = np.concatenate([np.asarray(val, dtype=np.intp) + o
                                             for val, o in zip(values, edge0)])
            elif rule == "concat":
                if isinstance(values[0], tuple):
                    kw[f.name] = tuple(x for val in values for x in val)
                else:
                    kw[f.name] = np.concatenate(values)
            elif rule == "goals":
                goals = np.concatenate([np.asarray(val, dtype=float).reshape(-1, 2)
                                        for val in values])
                kw[f.name] = goals[0].copy() if len(goals) == 1 else goals
            elif rule == "max":
                kw[f.name] = max(values)
            elif rule == "same":
                for j, other in enumerate(values[1:], 1):
                    if other != values[0]:
                        raise BatchError(
                            f"Network.union: field {f.name!r} differs between teams "
                            f"({values[0]!r} in team 0, {other!r} in team {j}); it must be "
                            "equal")
                kw[f.name] = values[0]
            elif rule == "edge_groups":
                groups: dict[Any, tuple[list[IntArray], list[Constraint]]] = {}
                for val, o in zip(values, edge0):
                    for kind, rows, items in val:
                        g = groups.setdefault(kind, ([], []))
                        g[0].append(np.asarray(rows, dtype=np.intp) + o)
                        g[1].extend(items)
                kw[f.name] = tuple((kind, np.concatenate(r), tuple(items))
                                   for kind, (r, items) in groups.items())
            elif rule == "index":
                continue
            elif rule == "alone":
                if any(val is not None for val in values):
                    raise BatchError(
                        f"Network.union: field {f.name!r} is set in a team: a scenario's "
                        "Collisions couple every robot of its world, and the teams of a "
                        "union share none; run such scenarios one by one")
                kw[f.name] = None
            else:
                raise BatchError(f"Network.union: field {f.name!r} has an unknown "
                                 f"union rule {rule!r}; the rules are "
                                 f"{sorted(UNION_RULES)}")
        kw["_index"] = {r: k for k, r in enumerate(names)}
        return cls(**kw)

    def evaluate(self, q_source: FloatArray, q_target: FloatArray
                 ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Every constraint edge at once: ``g`` (m,), ``∂g/∂q_source``, ``∂g/∂q_target`` (m, 2).

        Parameters
        ----------
        q_source, q_target : ndarray (m, 2)
            Source and target positions [m] of each edge, as the target sees them.
        """
        m = self.m
        if len(self._range_rows) == m:
            return range_evaluate(self._range_r2, q_source, q_target)
        g = np.empty(m)
        gs = np.empty((m, 2))
        gt = np.empty((m, 2))
        rr = self._range_rows
        if len(rr):
            g[rr], gs[rr], gt[rr] = range_evaluate(self._range_r2, q_source[rr], q_target[rr])
        for kind, rows, items in self._other:
            g[rows], gs[rows], gt[rows] = kind.evaluate_many(items, q_source[rows], q_target[rows])
        return g, gs, gt

    def constraint_values(self, positions: FloatArray) -> FloatArray:
        """``g`` of every edge (m,) from true positions (n, 2) [m]."""
        if np.shape(positions) != (self.n, 2):
            raise InvalidInputError(f"positions must have shape ({self.n}, 2), "
                                    f"got {np.shape(positions)}")
        q = np.asarray(positions)
        return self.evaluate(q.take(self.source, axis=0), q.take(self.target, axis=0))[0]

    def setpoints(self, positions: FloatArray) -> FloatArray:
        """Each robot's set-point (n, 2) [m] given the true positions (the lead's is its goal)."""
        if np.shape(positions) != (self.n, 2):
            raise InvalidInputError(f"positions must have shape ({self.n}, 2), "
                                    f"got {np.shape(positions)}")
        sp = np.asarray(positions).take(self.leader, axis=0) + self.offset
        sp[self.is_lead] = self.goal
        return sp


#: How :meth:`Network.union` joins a field across teams (``field.metadata["union"]``).
UNION_RULES = {
    "names": "robot names, prefixed by their team's label",
    "first_lead": "the first team's lead row",
    "robot_rows": "robot rows, concatenated and shifted by the team's first row",
    "edge_rows": "edge columns, concatenated and shifted by the team's first edge",
    "concat": "arrays or tuples concatenated in team order",
    "goals": "each team's lead goals stacked (L, 2); (2,) for one lead",
    "same": "equal in every team",
    "max": "the largest over the teams",
    "edge_groups": "constraint groups by type, edge columns shifted",
    "index": "rebuilt from the names",
    "alone": "None in every team (a field that couples every robot of one world)",
}


def _infer_rule(name: str, values: list[Any], ns: NDArray[np.intp],
                ms: NDArray[np.intp]) -> str:
    """The union rule of a field that does not declare one (see :class:`Network`)."""
    first = values[0]
    if isinstance(first, np.ndarray):
        if np.issubdtype(first.dtype, np.integer):
            raise BatchError(
                f"Network.union: field {name!r} is an integer array without a union rule: "
                f"declare field(metadata={{'union': ...}}), one of {sorted(UNION_RULES)}")
        per_part = all(isinstance(v, np.ndarray) and v.ndim >= 1
                       and v.shape[0] in (n, m) for v, n, m in zip(values, ns, ms))
        if per_part:
            return "concat"
    elif isinstance(first, tuple):
        if all(isinstance(v, tuple) and len(v) in (n, m) for v, n, m in zip(values, ns, ms)):
            return "concat"
    elif isinstance(first, (bool, int, float, str, np.number)) or first is None:
        return "same"
    raise BatchError(
        f"Network.union: cannot tell how to join field {name!r} "
        f"({type(first).__name__}): declare field(metadata={{'union': ...}}), one of "
        f"{sorted(UNION_RULES)}")
