"""The formation control graph ``G_f``, the constraint graph ``G_c`` and ``H`` (paper §II, §V)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import networkx as nx
import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import GraphError, InvalidTypeError
from .constraints import Constraint

__all__ = ["ConstraintGraph", "FormationGraph", "formation_graph_h"]


@v.checked_arguments
@dataclass(frozen=True)
class FormationGraph:
    """The formation control graph ``G_f``: a tree with one lead robot (Assumption 3).

    Parameters
    ----------
    lead : str
        The lead robot (no leader); it follows the navigation function to ``goal``.
    goal : (float, float)
        The lead robot's goal ``q_goal`` [m].
    edges : sequence of (leader, follower, offset)
        ``offset`` [m] = desired follower position minus leader position, world
        frame (the paper's ``q̄^d = −offset``).

    Raises
    ------
    GraphError
        Two lead robots, a robot with two leaders, a lead with a leader, a cycle,
        or a robot following itself.

    Examples
    --------
    >>> import qpformation as qf
    >>> f = qf.FormationGraph(lead="A", goal=(0.0, 5.0), edges=[("A", "B", (0.0, -1.0))])
    >>> {robot: p.tolist() for robot, p in f.setpoints((0.0, 0.0)).items()}
    {'A': [0.0, 0.0], 'B': [0.0, -1.0]}
    """

    lead: str
    goal: tuple[float, float]
    edges: Sequence[tuple[str, str, tuple[float, float]]] = field(default=())
    _robots: tuple[str, ...] = field(init=False, repr=False, compare=False)
    _leader: dict[str, str] = field(init=False, repr=False, compare=False)
    _order: tuple[int, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        v.name(self.lead, "FormationGraph.lead")
        object.__setattr__(self, "goal", v.point(self.goal, "FormationGraph.goal"))
        if isinstance(self.edges, (str, bytes)) or not isinstance(self.edges, Iterable):
            raise InvalidTypeError(f"FormationGraph.edges must be a sequence, got {self.edges!r}")
        edges = []
        leader_of: dict[str, str] = {}
        for k, e in enumerate(self.edges):
            if type(e) is tuple and len(e) == 3 and type(e[0]) is str and type(e[1]) is str \
                    and e[0] and e[1]:
                a, b = e[0], e[1]                     # the common case, checked without ABCs
            else:
                if not isinstance(e, Sequence) or len(e) != 3:
                    raise InvalidTypeError(
                        f"FormationGraph edge {k} must be (leader, follower, offset), got {e!r}")
                a = v.name(e[0], f"FormationGraph edge {k} leader")
                b = v.name(e[1], f"FormationGraph edge {k} follower")
            off = v.plain_point(e[2]) or v.point(e[2], f"FormationGraph edge {a}->{b} offset")
            if a == b:
                raise GraphError(f"FormationGraph edge {a}->{b}: a robot cannot follow itself")
            if b == self.lead:
                raise GraphError(
                    f"FormationGraph edge {a}->{b}: the lead robot {b!r} cannot have a leader")
            if b in leader_of:
                raise GraphError(
                    f"robot {b!r} has two leaders: {leader_of[b]!r} and {a!r} "
                    "(Assumption 3: in-degree 1)")
            leader_of[b] = a
            edges.append((a, b, off))
        object.__setattr__(self, "edges", tuple(edges))
        robots = {self.lead} | set(leader_of) | set(leader_of.values())
        leads = sorted(r for r in robots if r not in leader_of)
        if len(leads) > 1:
            others = [r for r in leads if r != self.lead]
            raise GraphError(
                f"two lead robots: {self.lead!r} and {others[0]!r} ({others[0]!r} has no "
                "leader); exactly one robot may have no leader")
        # in-degree 1 everywhere but the lead: a robot not reached from the lead is on a cycle
        children: dict[str, list[int]] = {}
        for k, (a, _, _) in enumerate(edges):
            children.setdefault(a, []).append(k)
        reached = {self.lead}
        order: list[int] = []                  # edges, each after its leader's own edge
        frontier = [self.lead]
        while frontier:
            r = frontier.pop()
            for k in children.get(r, ()):
                b = edges[k][1]
                reached.add(b)
                order.append(k)
                frontier.append(b)
        if len(reached) != len(robots):
            start = sorted(robots - reached)[0]
            cycle = [start]
            seen = {start}
            r = leader_of[start]
            while r not in seen:
                cycle.append(r)
                seen.add(r)
                r = leader_of[r]
            raise GraphError(
                "cycle in the formation control graph: "
                + " -> ".join(reversed(cycle + [cycle[0]])) + " (Assumption 3: acyclic)")
        names = dict.fromkeys([self.lead])
        for a, b, _ in edges:
            names.setdefault(a)
            names.setdefault(b)
        object.__setattr__(self, "_robots", tuple(names))
        object.__setattr__(self, "_leader", leader_of)
        object.__setattr__(self, "_order", tuple(order))

    @property
    def robots(self) -> tuple[str, ...]:
        """The robots of ``G_f``, the lead first, then in order of the edges."""
        return self._robots

    def leader_of(self, robot: str) -> str | None:
        """The leader of ``robot`` (``None`` for the lead).

        Raises
        ------
        GraphError
            ``robot`` is not in the graph.
        """
        if robot in self._leader:
            return self._leader[robot]
        if robot == self.lead:
            return None
        raise GraphError(f"robot {robot!r} is not in the formation control graph")

    def setpoints(self, lead_position: Sequence[float] | None = None
                  ) -> dict[str, NDArray[np.float64]]:
        """Every robot's set-point [m] with the lead at ``lead_position`` (default: goal)."""
        lead = self.goal if lead_position is None else v.point(
            lead_position, "FormationGraph.setpoints: lead_position")
        pos = {self.lead: np.asarray(lead, dtype=float)}
        for k in self._order:                  # each edge after its leader's own
            a, b, off = self.edges[k]
            pos[b] = pos[a] + np.asarray(off)
        return pos

    def to_networkx(self) -> nx.DiGraph:
        """``G_f`` as a networkx ``DiGraph`` (edge attribute ``offset``)."""
        G = nx.DiGraph()
        G.add_nodes_from(self.robots)
        for a, b, off in self.edges:
            G.add_edge(a, b, offset=off, kind="formation")
        return G

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        return {"lead": self.lead, "goal": list(self.goal),
                "edges": [[a, b, list(o)] for a, b, o in self.edges]}


@v.checked_arguments
@dataclass(frozen=True)
class ConstraintGraph:
    """The constraint graph ``G_c``: constraint edges ``(source, target)``.

    Parameters
    ----------
    constraints : sequence of Constraint
        In the order of the columns of ``SimResult.constraint_values``.

    Examples
    --------
    >>> import qpformation as qf
    >>> graph = qf.ConstraintGraph([qf.RangeConstraint("R2", "R1"),
    ...                             qf.RangeConstraint("R3", "R2")])
    >>> len(graph), [c.label for c in graph]
    (2, ['R2->R1', 'R3->R2'])
    """

    constraints: Sequence[Constraint] = ()

    def __post_init__(self) -> None:
        if isinstance(self.constraints, Constraint) or not isinstance(self.constraints, Iterable):
            raise InvalidTypeError(
                f"ConstraintGraph takes a sequence of constraints, got {self.constraints!r}")
        cs = tuple(self.constraints)
        for k, c in enumerate(cs):
            if not isinstance(c, Constraint):
                raise InvalidTypeError(f"ConstraintGraph item {k} is not a Constraint: {c!r}")
        object.__setattr__(self, "constraints", cs)

    def __len__(self) -> int:
        return len(self.constraints)

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(self.constraints)

    def __getitem__(self, k: int) -> Constraint:
        return self.constraints[k]

    @property
    def labels(self) -> tuple[str, ...]:
        """Edge labels ``'source->target'`` in order."""
        return tuple(c.label for c in self.constraints)

    @property
    def robots(self) -> set[str]:
        """Every robot named by an edge."""
        return {r for c in self.constraints for r in (c.source, c.target)}

    def to_networkx(self) -> nx.DiGraph:
        """``G_c`` as a networkx ``DiGraph`` (edge attribute ``constraint``)."""
        G = nx.DiGraph()
        for c in self.constraints:
            G.add_edge(c.source, c.target, constraint=c, kind="constraint")
        return G


def formation_graph_h(formation: FormationGraph, constraints: ConstraintGraph,
                      g: Sequence[float] | NDArray[np.float64]) -> nx.DiGraph:
    """The time-varying formation graph ``H = Ē_f ∪ Ē_c`` at one instant (paper §V).

    ``Ē_f``: a control edge ``(leader, follower)`` is kept iff every constraint that
    targets the follower has ``g < 0`` (the reading of the paper's indices in
    ``docs/design.md``, *How the paper is read*).
    ``Ē_c``: the active constraint edges, ``g >= δ``.

    Parameters
    ----------
    g : sequence of float, shape (m,)
        Constraint values in ``constraints`` order.

    Returns
    -------
    networkx.DiGraph
        Edges carry ``kind`` = ``"formation"`` or ``"constraint"``.

    Examples
    --------
    >>> import qpformation as qf
    >>> from qpformation.model import formation_graph_h
    >>> s = qf.scenarios.paper_line()
    >>> H = formation_graph_h(s.formation, s.constraints, g=[-1.0, 0.1])   # R3 unsafe
    >>> sorted(H.edges(data="kind"))
    [('R2', 'R3', 'formation'), ('R3', 'R2', 'constraint')]
    """
    try:
        g = np.asarray(g, dtype=float)
    except (TypeError, ValueError):
        raise InvalidTypeError(f"g must be numbers, one per constraint edge, got {g!r}") from None
    if g.shape != (len(constraints),):
        raise GraphError(f"g must have one value per constraint edge ({len(constraints)}), "
                         f"got shape {g.shape}")
    violated = {c.target for c, gv in zip(constraints, g) if gv >= 0}
    H = nx.DiGraph()
    H.add_nodes_from(formation.robots)
    for a, b, off in formation.edges:
        if b not in violated:
            H.add_edge(a, b, kind="formation", offset=off)
    for c, gv in zip(constraints, g):
        if gv >= c.delta:
            if H.has_edge(c.source, c.target):
                H.edges[c.source, c.target]["kind"] = "both"
            else:
                H.add_edge(c.source, c.target, kind="constraint", g=float(gv))
    return H
