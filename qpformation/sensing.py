"""What robots sense of each other: the views the simulator hands the controllers.

The default, :class:`PerfectSensing`, is exact and instantaneous; :class:`Sensing`
adds what the paper's real robots suffer (§VI): position noise on what each robot
sees of the others (growing with distance if asked), a sensing range beyond which a
neighbour is not seen at all (the paper's cameras are blind at 2 m), latency of
neighbour information and lost messages. In both, a
robot's estimate of a neighbour's velocity is the finite difference of what it saw
over the last control period (the estimate a real follower can make, §III), and the
faults that touch sensing (:class:`~qpformation.faults.Fail`,
:class:`~qpformation.faults.SensorDropout`) are honoured.

Every view is one *message*: per formation edge, the follower's view of its leader;
per constraint edge, the target's view of the source and the source's view of the
target (the second drawn from a stream of its own, so that adding it left the
first views of every seed as they were). A robot's view of itself is
exact. A view that is not refreshed at a step (out of range, lost, a sensing
fault) is held, and :class:`Sensing`'s sensors say so in ``Views.leader_seen``,
``source_seen`` and ``target_seen``, which the simulator records in
``SimResult.info``. A sensor with ``exact = True`` promises that its views are the true
positions, so the simulator may record the constraint values the controller saw.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from . import _validate as v
from . import limits
from .controllers.base import Views
from .errors import InvalidInputError, InvalidTypeError, SensingRangeWarning
from .faults import Fault
from .scenario import Network

__all__ = ["PerfectSensing", "Sensing", "Sensor", "SensorModel"]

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
    """Velocity estimates from the previous observation (zero at the first one).

    ``smoothing`` > 0 [s] passes the finite difference through a first-order
    low-pass filter of that time constant.
    """

    def __init__(self, dt: float, smoothing: float = 0.0):
        self.dt = dt
        self.gain = dt / (smoothing + dt)
        self.prev: tuple[FloatArray, FloatArray] | None = None
        self.est: tuple[FloatArray, FloatArray] | None = None

    def __call__(self, leader: FloatArray, source: FloatArray) -> tuple[FloatArray, FloatArray]:
        if self.prev is None:
            lv, sv = np.zeros_like(leader), np.zeros_like(source)
        else:
            lv = (leader - self.prev[0]) / self.dt
            sv = (source - self.prev[1]) / self.dt
            if self.est is not None and self.gain < 1.0:
                lv = self.est[0] + self.gain * (lv - self.est[0])
                sv = self.est[1] + self.gain * (sv - self.est[1])
        self.prev = (leader, source)
        self.est = (lv, sv)
        return lv, sv


class _PerfectSensor:
    exact = True

    def __init__(self, network: Network, dt: float):
        self.net = network
        self.fd = _FiniteDifference(dt)

    def observe(self, t: float, positions: FloatArray) -> Views:
        leader = positions[self.net.leader]
        source = positions[self.net.source]
        lv, sv = self.fd(leader, source)
        return Views(t, positions, leader, source, lv, sv, positions[self.net.target])


@v.checked_arguments
@dataclass(frozen=True)
class PerfectSensing:
    """Exact, instantaneous sensing of every neighbour (the default)."""

    def make(self, network: Network, dt: float, seed: int = 0,
             faults: tuple[Any, ...] = ()) -> Sensor:
        """A perfect sensor (one that honours the sensing faults if there are any)."""
        _check_seed(seed, dt)
        if any(_touches_sensing(f) for f in faults):
            return _Sensor(network, dt, seed, faults)
        return _PerfectSensor(network, dt)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        return {"type": "PerfectSensing"}


def _check_seed(seed: Any, dt: float) -> None:
    """Refuse a seed that is not an integer >= 0 (numpy's generators need one), or ``dt <= 0``."""
    v.real(dt, "sensing: dt", positive=True)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InvalidTypeError(f"seed must be an integer >= 0, got {seed!r}")
    if seed < 0:
        raise InvalidInputError(f"seed must be an integer >= 0, got {seed!r}")


def _touches_sensing(fault: Any) -> bool:
    """Whether a fault overrides :meth:`Fault.silent` or :meth:`Fault.blind`."""
    kind = type(fault)
    return (getattr(kind, "silent", Fault.silent) is not Fault.silent
            or getattr(kind, "blind", Fault.blind) is not Fault.blind)


class _Sensor:
    """Noisy, late, lossy messages between robots, with the sensing faults.

    ``exact`` is set by the sensing model that makes it (False: the views may
    differ from the true positions).

    Message rows: ``n`` leader views (row ``i``: follower ``i`` of ``leader[i]``; the
    lead's row is its own position, not a message), ``m`` source views (row
    ``n + e``: target of edge ``e`` of its source), then ``m`` target views (row
    ``n + m + e``: source of edge ``e`` of its target). Noise and losses of the last
    ``m`` rows come from a second generator seeded from the same seed.
    """

    def __init__(self, network: Network, dt: float, seed: int, faults: Sequence[Any],
                 noise_std: float = 0.0, latency: float = 0.0, loss_probability: float = 0.0,
                 velocity_smoothing: float = 0.0, sensing_range: float = math.inf,
                 noise_per_metre: float = 0.0):
        net = self.net = network
        n = net.n
        self.dt = dt
        self.observed = np.concatenate([net.leader, net.source, net.target])   # who is seen
        self.observer = np.concatenate([np.arange(n), net.target, net.source])  # who sees
        self.is_message = np.concatenate([~net.is_lead, np.ones(2 * net.m, dtype=bool)])
        self.rng = np.random.default_rng(seed)
        self.rng_reverse = np.random.default_rng([seed, 1])
        self.forward = n + net.m
        self.noise_std = noise_std
        self.noise_per_metre = noise_per_metre
        self.range = sensing_range
        self.loss = loss_probability
        self.latency = latency
        delay = round(latency / dt, 9)
        self.lag = int(math.floor(delay))
        self.frac = delay - self.lag
        self.size = self.lag + 2
        self.buffer: FloatArray | None = None
        self.k = 0
        self.held: FloatArray | None = None
        index = {r: i for i, r in enumerate(net.robots)}
        # a silent robot's last message is the one of the first control sample at or
        # after its fault's start: the sample at which the simulator stops it
        self.silent = [(f, index[f.robot], math.ceil(f.start / dt - 1e-9) * dt) for f in faults
                       if getattr(type(f), "silent", Fault.silent) is not Fault.silent]
        self.blind = [(f, index[f.robot]) for f in faults
                      if getattr(type(f), "blind", Fault.blind) is not Fault.blind]
        self.fd = _FiniteDifference(dt, velocity_smoothing)
        self.exact = False

    def _delayed(self, positions: FloatArray) -> FloatArray:
        """True positions ``latency`` ago (linear between samples; the start before t = 0)."""
        if self.buffer is None:
            self.buffer = np.repeat(positions[None], self.size, axis=0)
        k = self.k
        self.buffer[k % self.size] = positions
        a = self.buffer[max(k - self.lag, 0) % self.size]
        if self.frac == 0.0:
            return a
        b = self.buffer[max(k - self.lag - 1, 0) % self.size]
        return (1.0 - self.frac) * a + self.frac * b

    def observe(self, t: float, positions: FloatArray) -> Views:
        """The views at ``t`` [s] (called once per control step, in order)."""
        net = self.net
        n = net.n
        rows, fw = len(self.observed), self.forward
        then = self._delayed(positions)
        content = then[self.observed]
        limited = math.isfinite(self.range)
        distance = (np.linalg.norm(content - then[self.observer], axis=1)
                    if self.noise_per_metre != 0 or limited else None)
        if distance is not None and self.noise_per_metre != 0:
            # σ(d) = σ0 + σ1·d, d: how far the observed robot was from its observer
            sigma = np.maximum(self.noise_std + self.noise_per_metre * distance, 0.0)[:, None]
            content[:fw] += self.rng.normal(0.0, 1.0, size=(fw, 2)) * sigma[:fw]
            content[fw:] += self.rng_reverse.normal(0.0, 1.0, size=(rows - fw, 2)) * sigma[fw:]
        elif self.noise_std > 0:
            content[:fw] += self.rng.normal(0.0, self.noise_std, size=(fw, 2))
            content[fw:] += self.rng_reverse.normal(0.0, self.noise_std, size=(rows - fw, 2))
        if self.held is None:                  # the robots start knowing each other
            self.held = content.copy()
            fresh = np.ones(rows, dtype=bool)
        else:
            received = self.is_message.copy()
            if distance is not None and limited:
                received &= distance <= self.range          # beyond the range: not seen
            if self.loss > 0:
                received[:fw] &= self.rng.random(fw) >= self.loss
                received[fw:] &= self.rng_reverse.random(rows - fw) >= self.loss
            if self.silent:
                mute = np.zeros(n, dtype=bool)
                sent = t - self.latency                 # when the content was sent
                for f, row, last in self.silent:
                    mute[row] |= f.silent(sent) and sent > last + 1e-9 * self.dt
                received &= ~mute[self.observed]
            if self.blind:
                frozen = np.zeros(n, dtype=bool)
                for f, row in self.blind:
                    frozen[row] |= f.blind(t)
                received &= ~frozen[self.observer]
            self.held[received] = content[received]
            fresh = received | ~self.is_message
        self.k += 1
        leader = self.held[:n].copy()
        leader[net.is_lead] = positions[net.is_lead]
        source = self.held[n:fw].copy()
        lv, sv = self.fd(leader, source)
        return Views(t, positions, leader, source, lv, sv, self.held[fw:].copy(),
                     fresh[:n].copy(), fresh[n:fw].copy(), fresh[fw:].copy())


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

    def make(self, network: Network, dt: float, seed: int = 0,
             faults: tuple[Any, ...] = ()) -> Sensor:
        """A fresh sensor for one run, seeded with ``seed``.

        Warns :class:`~qpformation.SensingRangeWarning` if a range constraint of
        ``network`` has its radius beyond ``sensing_range``.
        """
        _check_seed(seed, dt)
        limits.check_latency_buffer(float(self.latency), dt, network.n)
        radius = network.range_radius
        beyond = np.flatnonzero(radius > self.sensing_range)
        if len(beyond):
            e = int(beyond[0])
            more = f" (and {len(beyond) - 1} more edges)" if len(beyond) > 1 else ""
            warnings.warn(f"constraint {network.constraints[e].label}: its radius "
                          f"{radius[e]:g} m is beyond Sensing.sensing_range "
                          f"{self.sensing_range:g} m{more}: its robots can break it without "
                          "seeing each other", SensingRangeWarning, stacklevel=2)
        sensor = _Sensor(network, dt, int(seed), faults, float(self.noise_std),
                         float(self.latency), float(self.loss_probability),
                         float(self.velocity_smoothing), float(self.sensing_range),
                         float(self.noise_per_metre))
        sensor.exact = self.exact and not any(_touches_sensing(f) for f in faults)
        return sensor

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description (``sensing_range``: None when unlimited)."""
        return {"type": "Sensing", "noise_std": self.noise_std, "latency": self.latency,
                "loss_probability": self.loss_probability,
                "velocity_smoothing": self.velocity_smoothing,
                "sensing_range": (None if math.isinf(self.sensing_range)
                                  else self.sensing_range),
                "noise_per_metre": self.noise_per_metre}
