"""Test scenarios among obstacles: the corridor, a triangle wider than a gap."""

from __future__ import annotations

import qpformation as qf

CORRIDOR = qf.SphereWorld(bounds=((0.0, 3.0), 8.0),
                          obstacles=[((-1.3, 3.0), 0.8), ((1.3, 3.0), 0.8)], name="corridor")


def corridor(**kw) -> qf.Scenario:
    """A triangle wider than the gap between two obstacles: it must deform to pass."""
    f = qf.FormationGraph(lead="R1", goal=(0.0, 7.0),
                          edges=[("R1", "R2", (-0.8, -0.8)), ("R1", "R3", (0.8, -0.8))])
    cons: list[qf.Constraint] = [qf.RangeConstraint("R2", "R1", radius=1.6, critical_radius=1.3),
                                 qf.RangeConstraint("R3", "R1", radius=1.6, critical_radius=1.3)]
    cons += [qf.ObstacleConstraint(r, c, rad, rad + 0.3)
             for r in ("R1", "R2", "R3") for c, rad in CORRIDOR.obstacles]
    cons.append(qf.CollisionConstraint("R2", "R3", 0.4, 0.6))
    return qf.Scenario(formation=f, constraints=cons, world=CORRIDOR,
                       initial={"R1": (0.0, -1.0), "R2": (-0.8, -1.8), "R3": (0.8, -1.8)},
                       **{"duration": 60.0, **kw})
