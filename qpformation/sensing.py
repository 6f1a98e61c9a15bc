"""What robots sense of each other: the views the simulator hands the controllers.

The default, :class:`PerfectSensing`, is exact and instantaneous; a robot's
estimate of a neighbour's velocity is the finite difference of what it saw over the
last control period (the estimate a real follower can make, §III).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .controllers.base import Views
from .scenario import Network

__all__ = ["PerfectSensing", "Sensor", "SensorModel"]

FloatArray = NDArray[np.float64]


class Sensor(Protocol):
    """A per-run sensing process: true positions in, every robot's views out."""

    def observe(self, t: float, positions: FloatArray) -> Views:
        """The views at time ``t`` [s] from the true reference points (n, 2) [m]."""
        ...


class SensorModel(Protocol):
    """A scenario's sensing option: makes a fresh :class:`Sensor` for each run."""

    def make(self, network: Network, dt: float, seed: int, faults: tuple[Any, ...]) -> Sensor:
        """A sensor for one run (seeded, so runs are reproducible)."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        ...


class _FiniteDifference:
    """Velocity estimates from the previous observation (zero at the first one)."""

    def __init__(self, dt: float):
        self.dt = dt
        self.prev: tuple[FloatArray, FloatArray] | None = None

    def __call__(self, leader: FloatArray, source: FloatArray) -> tuple[FloatArray, FloatArray]:
        if self.prev is None:
            lv, sv = np.zeros_like(leader), np.zeros_like(source)
        else:
            lv = (leader - self.prev[0]) / self.dt
            sv = (source - self.prev[1]) / self.dt
        self.prev = (leader, source)
        return lv, sv


class _PerfectSensor:
    def __init__(self, network: Network, dt: float):
        self.net = network
        self.fd = _FiniteDifference(dt)

    def observe(self, t: float, positions: FloatArray) -> Views:
        leader = positions[self.net.leader]
        source = positions[self.net.source]
        lv, sv = self.fd(leader, source)
        return Views(t, positions, leader, source, lv, sv)


@dataclass(frozen=True)
class PerfectSensing:
    """Exact, instantaneous sensing of every neighbour (the default)."""

    def make(self, network: Network, dt: float, seed: int = 0,
             faults: tuple[Any, ...] = ()) -> Sensor:
        """A perfect sensor."""
        return _PerfectSensor(network, dt)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        return {"type": "PerfectSensing"}
