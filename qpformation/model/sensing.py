"""What robots sense of each other, as a scenario states it: perfect, or noisy, late, lossy."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import InvalidInputError
from .network import Network
from .views import Views

__all__ = ["PerfectSensing", "Sensing", "Sensor", "SensorModel"]


FloatArray = NDArray[np.float64]


class Sensor(Protocol):
    """A per-run sensing process: true positions in, every robot's views out."""

    def observe(self, t: float, positions: FloatArray) -> Views:
        """The views at time ``t`` [s] from the true reference points (n, 2) [m]."""
        ...


class SensorModel(Protocol):
    """A scenario's own sensing option: makes a fresh :class:`Sensor` for each run.

    :class:`PerfectSensing` and :class:`Sensing` are the simulator's own (it makes
    their sensors, :func:`qpformation.sim.sensors.make_sensor`); any other object given
    as ``Scenario(sensing=...)`` must have this ``make``.

    Examples
    --------
    >>> from qpformation.model import SensorModel
    >>> [name for name in ("make", "to_dict") if hasattr(SensorModel, name)]
    ['make', 'to_dict']
    """

    def make(self, network: Network, dt: float, seed: int, faults: tuple[Any, ...]) -> Sensor:
        """A sensor for one run (seeded, so runs are reproducible)."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        ...


@v.checked_arguments
@dataclass(frozen=True)
class PerfectSensing:
    """Exact, instantaneous sensing of every neighbour (the default).

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=1.0)
    >>> scenario.sensing is None or isinstance(scenario.sensing, qf.PerfectSensing)
    True
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())      # views are the truth
    """

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        return {"type": "PerfectSensing"}


@v.checked_arguments
@dataclass(frozen=True)
class Sensing:
    """Imperfect sensing: noise, range, latency and loss of what each robot sees of the others.

    Each view a robot has of another (its leader; the source of each constraint that
    targets it; the target of each constraint it induces) is a message, sent every
    control step:

    - its content is the other's reference point as it was ``latency`` seconds ago
      (linear interpolation between control samples; before ``t = 0``, the start),
      plus independent Gaussian noise on each coordinate of standard deviation

      .. math:: \\sigma(d) = \\sigma_0 + \\sigma_1 d

      (``noise_std`` and ``noise_per_metre``; ``d`` [m] is the distance between
      the two robots when the view was taken: §VI's cameras lose resolution with
      distance);
    - it is not seen when ``d > sensing_range`` (§VI: the cameras are blind at
      2 m), and is lost with probability ``loss_probability`` (independently per
      message and step); either way the last received one is held, and the
      views say so (``Views.leader_seen``, ``source_seen``, ``target_seen``;
      ``SimResult.info["seen_leader"]``, ``["seen_source"]``, ``["seen_target"]``);
    - messages of a robot that has failed (:class:`~qpformation.faults.Fail`) are
      never sent, and a robot whose sensors drop out
      (:class:`~qpformation.faults.SensorDropout`) receives none.

    A robot knows its own position exactly, and every robot knows the others'
    initial positions (at ``t = 0`` every view is fresh, at any range). Velocity
    estimates are the finite difference of the views over the last control period,
    low-pass filtered with time constant ``velocity_smoothing`` if it is positive.
    The noise and the losses are drawn from the ``seed`` of
    :func:`~qpformation.simulate`: the same seed gives the same run.

    Parameters
    ----------
    noise_std : float
        ``σ0`` >= 0, the position noise's standard deviation at distance 0 [m].
    latency : float
        Age >= 0 of neighbour information [s].
    loss_probability : float
        Probability in ``[0, 1)`` that a message is lost.
    velocity_smoothing : float
        Time constant >= 0 of the velocity estimates' low-pass filter [s].
    sensing_range : float
        Distance > 0 beyond which a neighbour is not seen [m] (``inf``: no limit).
    noise_per_metre : float
        ``σ1``, growth of the noise's standard deviation with distance [m/m]. It
        may be negative only with a finite ``sensing_range`` at which ``σ(d)`` is
        still >= 0.

    Raises
    ------
    QPFormationError
        A negative ``noise_std``, ``latency`` or ``velocity_smoothing``, a
        ``loss_probability`` outside ``[0, 1)``, a ``sensing_range`` that is not
        > 0 (NaN, negative, zero), or a noise law ``σ(d)`` that is negative at some
        distance within the range; the message names the field (and the distance).

    Warns
    -----
    SensingRangeWarning
        When a sensor is made for a team with a range constraint whose radius is
        beyond ``sensing_range``: that constraint can be violated unseen.

    Examples
    --------
    >>> import qpformation as qf
    >>> noisy = qf.Sensing(noise_std=0.01, latency=0.1, loss_probability=0.1)
    >>> scenario = qf.scenarios.paper_line(sensing=noisy, duration=1.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching(), seed=3)
    >>> result.positions.shape
    (21, 3, 2)
    """

    noise_std: float = 0.0
    latency: float = 0.0
    loss_probability: float = 0.0
    velocity_smoothing: float = 0.0
    sensing_range: float = math.inf
    noise_per_metre: float = 0.0

    def __post_init__(self) -> None:
        for name in ("noise_std", "latency", "velocity_smoothing"):
            v.real(getattr(self, name), f"Sensing.{name}", nonnegative=True)
        p = v.real(self.loss_probability, "Sensing.loss_probability")
        if not 0.0 <= p < 1.0:
            raise InvalidInputError(f"Sensing.loss_probability must be in [0, 1), got {p}")
        reach = v.real(self.sensing_range, "Sensing.sensing_range", positive=True,
                       allow_inf=True)
        slope = v.real(self.noise_per_metre, "Sensing.noise_per_metre")
        if slope < 0:
            s0 = float(self.noise_std)
            if not math.isfinite(reach) or s0 + slope * reach < 0:
                within = (f"within sensing_range {reach:g} m" if math.isfinite(reach)
                          else "and sensing_range is unlimited")
                raise InvalidInputError(
                    f"Sensing.noise_per_metre = {slope:g} makes the noise law σ(d) = "
                    f"noise_std + noise_per_metre·d = {s0:g} + ({slope:g})·d negative "
                    f"beyond d = {s0 / -slope:.6g} m, {within}")

    @property
    def exact(self) -> bool:
        """Whether it is perfect sensing after all (no noise, range, latency or loss)."""
        return (self.noise_std == 0 and self.noise_per_metre == 0 and self.latency == 0
                and self.loss_probability == 0 and math.isinf(self.sensing_range))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description (``sensing_range``: None when unlimited)."""
        return {"type": "Sensing", "noise_std": self.noise_std, "latency": self.latency,
                "loss_probability": self.loss_probability,
                "velocity_smoothing": self.velocity_smoothing,
                "sensing_range": (None if math.isinf(self.sensing_range)
                                  else self.sensing_range),
                "noise_per_metre": self.noise_per_metre}
