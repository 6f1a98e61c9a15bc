"""ORCA (optimal reciprocal collision avoidance, RVO2) as a controller, through ``pyrvo``.

The baseline the crowd experiments compare the sampled filter with. Each step every
robot's preferred velocity is the nominal the filter would filter (eq. 3, saturated by
norm to its speed limit), and ORCA's velocity is its command. How the scenario is
mapped onto ORCA's model (discs, velocities planned over a time horizon) is
``docs/design.md``, *ORCA side by side*. Needs the extra ``qpformation[orca]``.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import InvalidInputError, MissingExtraError
from ..laws import team_terms
from ..model.network import Network
from ..model.obstacles import ObstacleConstraint
from ..model.robots import saturate
from ..model.views import Views
from .base import ControlOutput, refuse_nominal

__all__ = ["OBSTACLE_SIDES", "OrcaController"]

FloatArray = NDArray[np.float64]

#: Sides of the polygon ORCA gets for a disk obstacle (circumscribed about the disk shrunk
#: by the agents' radius, so that the discs keep their centres out of the disk).
OBSTACLE_SIDES = 16


def _pyrvo() -> Any:
    try:
        import pyrvo
    except ImportError as exc:
        raise MissingExtraError(
            f"the orca controller needs pyrvo ({exc.name} is missing): "
            "pip install 'qpformation[orca]'") from None
    return pyrvo


@v.checked_arguments
class OrcaController:
    """ORCA's velocities for every robot (RVO2 through ``pyrvo``), from eq. 3's nominal.

    Parameters
    ----------
    gain : float
        ``k`` [1/s] of the nominal (eq. 3), ORCA's preferred velocity after
        saturation to each robot's speed limit.
    neighbor_dist : float
        How far an agent looks for neighbours [m] (RVO2 ``neighborDist``).
    max_neighbors : int
        How many of them it takes into account (``maxNeighbors``).
    time_horizon, time_horizon_obst : float
        Horizons [s] over which its velocity is safe against agents and obstacles
        (``timeHorizon``, ``timeHorizonObst``).
    radius : float, optional
        The agents' radius [m]; default half the scenario's
        ``Collisions.min_distance`` (two discs touch at ``d``), else 0.2.
    perturbation : float
        Each step every preferred velocity is moved by up to this much [m/s] in a
        random direction (uniform radius and angle, seeded at ``reset`` with
        ``seed``), as RVO2's own circle example does "to avoid deadlocks due to
        perfect symmetry"; 0: none.
    seed : int
        Seed of the perturbation.
    name : str

    Raises
    ------
    MissingExtraError
        ``pyrvo`` is not installed (the message gives the install command).
    InvalidInputError
        A non-positive distance, horizon, radius or neighbour count, naming it.

    Examples
    --------
    >>> import qpformation as qf
    >>> orca = qf.controllers.OrcaController(time_horizon=2.0)    # needs qpformation[orca]
    >>> run = qf.simulate(qf.scenarios.circle_swap(n=4, duration=1.0), orca)
    >>> run.positions.shape[1:]
    (4, 2)
    """

    def __init__(self, gain: float = 1.0, neighbor_dist: float = 3.0, max_neighbors: int = 10,
                 time_horizon: float = 2.0, time_horizon_obst: float = 2.0,
                 radius: float | None = None, perturbation: float = 1e-4, seed: int = 0,
                 name: str = "orca"):
        self._rvo = _pyrvo()
        self.gain = v.real(gain, "OrcaController.gain", positive=True)
        self.neighbor_dist = v.real(neighbor_dist, "OrcaController.neighbor_dist",
                                    positive=True)
        if isinstance(max_neighbors, bool) or not isinstance(max_neighbors, (int, np.integer)) \
                or max_neighbors < 1:
            raise InvalidInputError(f"OrcaController.max_neighbors must be a positive integer, "
                                    f"got {max_neighbors!r}")
        self.max_neighbors = int(max_neighbors)
        self.time_horizon = v.real(time_horizon, "OrcaController.time_horizon", positive=True)
        self.time_horizon_obst = v.real(time_horizon_obst, "OrcaController.time_horizon_obst",
                                        positive=True)
        self.radius = None if radius is None else v.real(radius, "OrcaController.radius",
                                                         positive=True)
        self.perturbation = v.real(perturbation, "OrcaController.perturbation",
                                   nonnegative=True)
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InvalidInputError(f"OrcaController.seed must be an integer >= 0, got {seed!r}")
        self.seed = int(seed)
        if not isinstance(name, str) or not name:
            raise InvalidInputError(f"OrcaController.name must be a non-empty string, "
                                    f"got {name!r}")
        self.name = name
        self._sim: Any = None
        self._net: Network | None = None

    def params(self) -> dict[str, Any]:
        """The parameters, JSON-able (stored in a run's metadata)."""
        return {"gain": self.gain, "neighbor_dist": self.neighbor_dist,
                "max_neighbors": self.max_neighbors, "time_horizon": self.time_horizon,
                "time_horizon_obst": self.time_horizon_obst, "radius": self.radius,
                "perturbation": self.perturbation, "seed": self.seed}

    def __repr__(self) -> str:
        return f"OrcaController({', '.join(f'{k}={val!r}' for k, val in self.params().items())})"

    def agent_radius(self, network: Network) -> float:
        """The discs' radius [m]: ``radius``, else ``Collisions.min_distance / 2``, else 0.2."""
        if self.radius is not None:
            return self.radius
        if network.collisions is not None:
            return 0.5 * float(network.collisions.min_distance)
        return 0.2

    def reset(self, network: Network, dt: float) -> None:
        """A fresh RVO2 simulator: one agent per robot, a polygon per disk obstacle."""
        dt = v.real(dt, "OrcaController: dt", positive=True)
        rvo = self._rvo
        radius = self.agent_radius(network)
        sim = rvo.RVOSimulator(dt, self.neighbor_dist, self.max_neighbors, self.time_horizon,
                               self.time_horizon_obst, radius, float(network.max_speed))
        for i in range(network.n):
            a = sim.add_agent((0.0, 0.0))
            sim.set_agent_max_speed(a, float(network.max_speeds[i]))
        seen = set()
        for c in network.constraints:
            if isinstance(c, ObstacleConstraint):
                key = (c.center, c.radius)
                if key in seen:
                    continue
                seen.add(key)
                # the obstacle keeps a robot's centre out of the disk of radius r, ORCA
                # keeps a disc of radius ρ out of the polygon: a polygon that holds
                # the disk of radius r − ρ keeps the centre outside r (counter-clockwise)
                inner = max(c.radius - radius, 0.5 * c.radius)
                big = inner / np.cos(np.pi / OBSTACLE_SIDES)
                ang = 2 * np.pi * np.arange(OBSTACLE_SIDES) / OBSTACLE_SIDES
                sim.add_obstacle([(float(c.center[0] + big * np.cos(t)),
                                   float(c.center[1] + big * np.sin(t))) for t in ang])
        if seen:
            sim.process_obstacles()
        self._sim = sim
        self._net = network
        self._dt = dt
        self._rng = np.random.default_rng(self.seed)

    def compute(self, network: Network, views: Views, nominal: Any = None) -> ControlOutput:
        """ORCA's velocity for every robot, its preferred velocity eq. 3's (saturated)."""
        refuse_nominal(self, nominal)
        if self._net is not network or self._sim is None:
            raise InvalidInputError("OrcaController.compute: call reset(network, dt) first")
        t0 = time.perf_counter()
        terms = team_terms(network, views, self.gain, False)                  # eq. 3
        pref = saturate(terms.u_nom, network.max_speeds)[0]
        if self.perturbation > 0:                # RVO2's own remedy for perfect symmetry
            ang = self._rng.uniform(0.0, 2 * np.pi, network.n)
            dist = self._rng.uniform(0.0, self.perturbation, network.n)
            pref = pref + dist[:, None] * np.stack([np.cos(ang), np.sin(ang)], axis=1)
        sim = self._sim
        own = views.own.tolist()
        prefs = pref.tolist()
        for i in range(network.n):
            sim.set_agent_position(i, own[i])
            sim.set_agent_pref_velocity(i, prefs[i])
        sim.do_step()
        u = np.empty((network.n, 2))
        for i in range(network.n):
            vel = sim.get_agent_velocity(i)
            u[i] = (vel.x, vel.y)
        took = time.perf_counter() - t0
        info = {"solve_time": np.full(network.n, took / max(network.n, 1))}
        return ControlOutput(u, terms.modes, np.full(network.n, np.nan), terms.g, terms.active,
                             info)
