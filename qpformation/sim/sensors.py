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
target (the second drawn from a stream of its own, so that the first views of a seed
do not depend on it). A robot's view of itself is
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
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from .. import limits
from ..errors import InvalidInputError, InvalidTypeError, SensingRangeWarning
from ..model.faults import Fail, Fault, SensorDropout, first_sample, touches_sensing
from ..model.network import Network
from ..model.sensing import PerfectSensing, Sensing, Sensor
from ..model.views import Views

__all__ = ["join_sensors", "check_seed", "make_sensor"]

FloatArray = NDArray[np.float64]




def _smoothing_gain(dt: float, smoothing: float) -> float:
    """The low-pass filter's gain ``dt / (smoothing + dt)`` (1: no filter) [dimensionless]."""
    return dt / (smoothing + dt)


class _FiniteDifference:
    """Velocity estimates from the previous observation (zero at the first one).

    ``smoothing`` > 0 [s] passes the finite difference through a first-order
    low-pass filter of that time constant (gain ``dt / (smoothing + dt)``);
    ``gains``, a pair of arrays (leader rows, source rows), gives each row its own
    gain instead (a gain of 1: no filter).
    """

    def __init__(self, dt: float, smoothing: float = 0.0,
                 gains: tuple[FloatArray, FloatArray] | None = None):
        self.dt = dt
        self.gain = _smoothing_gain(dt, smoothing)
        self.gains = None if gains is None else (gains[0][:, None], gains[1][:, None])
        self.prev: tuple[FloatArray, FloatArray] | None = None
        self.est: tuple[FloatArray, FloatArray] | None = None

    def __call__(self, leader: FloatArray, source: FloatArray) -> tuple[FloatArray, FloatArray]:
        if self.prev is None:
            lv, sv = np.zeros_like(leader), np.zeros_like(source)
        else:
            lv = (leader - self.prev[0]) / self.dt
            sv = (source - self.prev[1]) / self.dt
            if self.est is not None and self.gains is not None:
                gl, gs = self.gains
                lv = np.where(gl < 1.0, self.est[0] + gl * (lv - self.est[0]), lv)
                sv = np.where(gs < 1.0, self.est[1] + gs * (sv - self.est[1]), sv)
            elif self.est is not None and self.gain < 1.0:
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
        leader = positions.take(self.net.leader, axis=0)
        source = positions.take(self.net.source, axis=0)
        lv, sv = self.fd(leader, source)
        return Views(t, positions, leader, source, lv, sv,
                     positions.take(self.net.target, axis=0))




class _FaultMask:
    """Which robots a list of sensing faults flags at a time (silent, or blind).

    Entries are ``(fault, row, shift, after)``: robot ``row`` is flagged at ``t`` when
    ``fault.<kind>(t − shift)`` holds and ``t − shift > after``. The built-in faults
    (:class:`~qpformation.faults.Fail`'s ``silent``,
    :class:`~qpformation.faults.SensorDropout`'s ``blind``: intervals of time) are
    evaluated for every robot at once; any other fault by calling its method.
    """

    def __init__(self, n: int, entries: Sequence[tuple[Any, int, float, float]], kind: str):
        builtin = {"silent": Fail.silent, "blind": SensorDropout.blind}[kind]
        fast = [e for e in entries if getattr(type(e[0]), kind) is builtin]
        self.slow = [e for e in entries if getattr(type(e[0]), kind) is not builtin]
        self.n, self.kind = n, kind
        self.rows = np.array([e[1] for e in fast], dtype=np.intp)
        self.shift = np.array([e[2] for e in fast], dtype=float)
        self.after = np.array([e[3] for e in fast], dtype=float)
        self.lo = np.array([e[0].start for e in fast], dtype=float)
        self.hi = np.array([math.inf if kind == "silent" else e[0].end for e in fast],
                           dtype=float)
        self.any = bool(entries)

    def __call__(self, t: float) -> NDArray[np.bool_]:
        """The flags (n,) at ``t`` [s]."""
        flags = np.zeros(self.n, dtype=bool)
        if len(self.rows):
            at = t - self.shift
            flags[self.rows[(self.lo <= at) & (at < self.hi) & (at > self.after)]] = True
        for f, row, shift, after in self.slow:
            sent = t - shift
            flags[row] |= getattr(f, self.kind)(sent) and sent > after
        return flags


class _Sensor:
    """Noisy, late, lossy messages between robots, with the sensing faults: one run.

    It holds the run's parameters, its two generators and its sensing faults; the
    stepping is :class:`_SensorUnion`'s (a union of one when the run is alone).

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
        index = {r: i for i, r in enumerate(net.robots)}
        # a silent robot's last message is the one of the first control sample at or
        # after its fault's start: the sample at which the simulator stops it
        # (robot, content sent at t − latency, muted once sent after its last message)
        self.silent = [(f, index[f.robot], latency,
                        first_sample(f.start, dt) * dt + 1e-9 * dt) for f in faults
                       if getattr(type(f), "silent", Fault.silent) is not Fault.silent]
        self.blind = [(f, index[f.robot], 0.0, -math.inf) for f in faults
                      if getattr(type(f), "blind", Fault.blind) is not Fault.blind]
        self.gain = _smoothing_gain(dt, velocity_smoothing)          # of the velocity filter
        self.exact = False
        self._run: _SensorUnion | None = None

    def observe(self, t: float, positions: FloatArray) -> Views:
        """The views at ``t`` [s] (called once per control step, in order).

        The run is a :class:`_SensorUnion` of this one sensor: lone and batched runs
        share one implementation.
        """
        if self._run is None:
            self._run = _SensorUnion([self], [0])
        return self._run.observe(t, positions)


class _SensorUnion:
    """Several :class:`_Sensor` runs stepped as one, each on its own rows.

    What :func:`join_sensors` returns for a batch of scenarios with imperfect
    sensing: every step's work is one pass over the union's messages, and only the
    draws stay per run: each run's noise and losses come from its own two
    generators, in the order its lone sensor draws them, so the views are those of
    the runs' own sensors, bit for bit. Runs may differ in noise, range, loss,
    latency and smoothing (per-row parameters); they share ``dt``.

    Union message rows are the runs' message rows one run after the other (run
    ``i``: its ``n_i`` leader rows, ``m_i`` source rows, ``m_i`` target rows).
    """

    exact = False

    def __init__(self, sensors: Sequence[_Sensor], row0: Sequence[int]):
        self.sensors = list(sensors)
        self.dt = self.sensors[0].dt
        observed, observer, is_msg, lead_rows = [], [], [], []
        lrows, srows, trows = [], [], []
        run_of_row, base = [], 0
        for i, (sn, r0) in enumerate(zip(self.sensors, row0)):
            net = sn.net
            n, m = net.n, net.m
            observed.append(sn.observed + r0)
            observer.append(sn.observer + r0)
            is_msg.append(sn.is_message)
            lrows.append(base + np.arange(n))
            srows.append(base + n + np.arange(m))
            trows.append(base + n + m + np.arange(m))
            lead_rows.append(np.flatnonzero(net.is_lead) + r0)
            run_of_row.append(np.full(n + 2 * m, i))
            base += n + 2 * m
        self.observed = np.concatenate(observed)
        self.observer = np.concatenate(observer)
        self.is_message = np.concatenate(is_msg)
        self.lrows: Any = np.concatenate(lrows)
        self.srows: Any = np.concatenate(srows)
        self.trows: Any = np.concatenate(trows)
        if len(self.sensors) == 1:                   # one run: its blocks are contiguous
            n1, m1 = self.sensors[0].net.n, self.sensors[0].net.m
            self.lrows, self.srows = slice(0, n1), slice(n1, n1 + m1)
            self.trows = slice(n1 + m1, n1 + 2 * m1)
        self.lead = np.concatenate(lead_rows)
        run = np.concatenate(run_of_row)
        per = lambda name: np.array([getattr(sn, name) for sn in self.sensors])[run]  # noqa: E731
        # latency: each robot's views come from its own run's delayed positions
        lag_robot = np.concatenate([np.full(sn.net.n, sn.lag) for sn in self.sensors])
        frac_robot = np.concatenate([np.full(sn.net.n, sn.frac) for sn in self.sensors])
        self.lag, self.frac = lag_robot, frac_robot
        self.size = int(lag_robot.max(initial=0)) + 2
        same = len({(sn.lag, sn.frac) for sn in self.sensors}) == 1
        self.one_lag = (self.sensors[0].lag, self.sensors[0].frac) if same else None
        self.any_frac = bool((frac_robot != 0).any())
        self.buffer: FloatArray | None = None
        self.k = 0
        self.range = per("range")
        self.limited = bool(np.isfinite(self.range).any())
        self.noise_std = per("noise_std")
        self.noise_per_metre = per("noise_per_metre")
        self.sloped = self.noise_per_metre != 0
        self.loss = per("loss")
        # what one pass per step needs decided once: which parts run, and the constant
        # draws of the runs without noise or losses (concatenated, never written)
        self.any_sloped = bool(self.sloped.any())
        self.noisy = bool(self.any_sloped or (self.noise_std > 0).any())
        self.lossy = bool((self.loss > 0).any())
        # each run's draws go straight into one buffer per kind, at its own rows (the
        # rows of a run that does not draw stay 0: no noise, and a uniform of 0 is kept
        # at a loss probability of 0); the scale is applied to the whole buffer at once
        spans, start = [], 0
        for sn in self.sensors:
            rows = len(sn.observed)
            spans.append((sn, start, start + sn.forward, start + rows))
            start += rows
        self.draw_noise = [(sn.rng, sn.rng_reverse, slice(a, f), slice(f, b))
                           for sn, a, f, b in spans
                           if sn.noise_per_metre != 0 or sn.noise_std > 0]
        self.draw_loss = [(sn.rng, sn.rng_reverse, slice(a, f), slice(f, b))
                          for sn, a, f, b in spans if sn.loss > 0]
        # a sloped run draws N(0, 1) and is scaled by its sigma; a flat one by its std
        self.scale = np.where(self.sloped, 1.0, self.noise_std)[:, None]
        self.noise = np.zeros((base, 2))
        self.uniform = np.zeros(base)
        gain = np.array([sn.gain for sn in self.sensors])
        gains = (np.concatenate([np.full(sn.net.n, g) for sn, g in zip(self.sensors, gain)]),
                 np.concatenate([np.full(sn.net.m, g) for sn, g in zip(self.sensors, gain)]))
        self.fd = _FiniteDifference(self.dt, gains=gains if (gain < 1.0).any() else None)
        self.held: FloatArray | None = None
        self.n = sum(sn.net.n for sn in self.sensors)
        self.mute = _FaultMask(self.n, [(f, row + r0, shift, after)
                                        for sn, r0 in zip(self.sensors, row0)
                                        for f, row, shift, after in sn.silent], "silent")
        self.frozen = _FaultMask(self.n, [(f, row + r0, shift, after)
                                          for sn, r0 in zip(self.sensors, row0)
                                          for f, row, shift, after in sn.blind], "blind")
        self.rows = base

    def _delayed(self, positions: FloatArray) -> FloatArray:
        """Each robot's true position its run's ``latency`` ago (as :meth:`_Sensor._delayed`)."""
        if self.buffer is None:
            self.buffer = np.repeat(positions[None], self.size, axis=0)
        k, S = self.k, self.size
        self.buffer[k % S] = positions
        if self.one_lag is not None:                 # one latency for all: whole planes
            lag, frac = self.one_lag
            a = self.buffer[max(k - lag, 0) % S]
            if frac == 0.0:
                return a
            b = self.buffer[max(k - lag - 1, 0) % S]
            return (1.0 - frac) * a + frac * b
        rows = np.arange(self.n)
        a = self.buffer[np.maximum(k - self.lag, 0) % S, rows]
        if not self.any_frac:
            return a
        b = self.buffer[np.maximum(k - self.lag - 1, 0) % S, rows]
        mix = (1.0 - self.frac)[:, None] * a + self.frac[:, None] * b
        return np.where((self.frac == 0)[:, None], a, mix)

    def observe(self, t: float, positions: FloatArray) -> Views:
        """The union's views at ``t`` [s] (called once per control step, in order)."""
        then = self._delayed(positions)
        content = then.take(self.observed, axis=0)
        distance = None
        if self.limited or self.any_sloped:
            distance = np.linalg.norm(content - then.take(self.observer, axis=0), axis=1)
        if self.noisy:
            noise = self.noise
            for forward, reverse, fw, rv in self.draw_noise:   # each run's own streams
                forward.standard_normal(out=noise[fw])
                reverse.standard_normal(out=noise[rv])
            # N(0, std) as numpy's normal(0, std) draws it, to the bit: 0 + std · z
            # from the same standard normal draws
            noise = noise * self.scale
            noise += 0.0
            if distance is not None and self.any_sloped:
                sigma = np.maximum(self.noise_std + self.noise_per_metre * distance,
                                   0.0)[:, None]
                noise = np.where(self.sloped[:, None], noise * sigma, noise)
            content += noise
        if self.held is None:                  # the robots start knowing each other
            self.held = content.copy()
            fresh = np.ones(self.rows, dtype=bool)
        else:
            received = self.is_message.copy()
            if distance is not None and self.limited:
                received &= distance <= self.range          # beyond the range: not seen
            if self.lossy:
                uniform = self.uniform
                for forward, reverse, fw, rv in self.draw_loss:
                    forward.random(out=uniform[fw])
                    reverse.random(out=uniform[rv])
                received &= uniform >= self.loss
            if self.mute.any:
                received &= ~self.mute(t).take(self.observed)
            if self.frozen.any:
                received &= ~self.frozen(t).take(self.observer)
            _assign_rows(self.held, content, received)
            fresh = received | ~self.is_message
        self.k += 1
        held = self.held                                  # copies: held keeps the messages
        leader = _rows(held, self.lrows)
        leader[self.lead] = positions[self.lead]
        source = _rows(held, self.srows)
        lv, sv = self.fd(leader, source)
        return Views(t, positions, leader, source, lv, sv, _rows(held, self.trows),
                     _rows(fresh, self.lrows), _rows(fresh, self.srows),
                     _rows(fresh, self.trows))


def _rows(a: NDArray[Any], rows: Any) -> NDArray[Any]:
    """A copy of the rows ``rows`` (an index array or a slice) of ``a``.

    ``take`` along the first axis: the same values as ``a[rows]``, without fancy
    indexing's cost on arrays of pairs.
    """
    if isinstance(rows, slice):
        return a[rows].copy()
    return a.take(rows, axis=0)


def _assign_rows(dst: FloatArray, src: FloatArray, mask: NDArray[np.bool_]) -> None:
    """``dst[mask] = src[mask]`` for C-contiguous arrays (k, 2) of float64.

    Each row is moved as one 16-byte complex item: the same bytes, in one 1-D
    masked copy instead of a masked copy of pairs.
    """
    dst.view(np.complex128).reshape(-1)[mask] = src.view(np.complex128).reshape(-1)[mask]


def join_sensors(sensors: Sequence[Any], row0: Sequence[int]) -> Sensor | None:
    """One sensor for several runs stepped as one team, or None if they cannot join.

    ``sensors`` are the runs' own fresh sensors, run ``i`` on the union's robot rows
    from ``row0[i]``. Runs of :class:`Sensing` (and of :class:`PerfectSensing` with
    sensing faults) with one control period join into a :class:`_SensorUnion`, whose
    views equal the concatenation of the runs' own views; any other sensor: None.
    """
    if not sensors or any(type(s) is not _Sensor for s in sensors):
        return None
    if len({s.dt for s in sensors}) != 1:
        return None
    return _SensorUnion(sensors, row0)


def check_seed(seed: Any, dt: float) -> None:
    """Refuse a seed that is not an integer >= 0 (numpy's generators need one), or ``dt <= 0``."""
    v.real(dt, "sensing: dt", positive=True)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise InvalidTypeError(f"seed must be an integer >= 0, got {seed!r}")
    if seed < 0:
        raise InvalidInputError(f"seed must be an integer >= 0, got {seed!r}")


def make_sensor(sensing: Any, network: Network, dt: float, seed: int = 0,
                faults: Sequence[Any] = ()) -> Sensor:
    """A fresh sensor for one run of ``network`` at period ``dt`` [s], seeded with ``seed``.

    ``sensing`` is a scenario's sensing option: None or
    :class:`~qpformation.model.sensing.PerfectSensing` (exact views; with a fault that
    touches sensing, a sensor that honours it), a
    :class:`~qpformation.model.sensing.Sensing` (noise, range, latency, loss), or any
    object with ``make(network, dt, seed, faults)`` (:class:`SensorModel`).

    Warns
    -----
    SensingRangeWarning
        With :class:`Sensing`, for a range constraint whose radius is beyond
        ``sensing_range``: its robots can break it without seeing each other.
    """
    faults = tuple(faults)
    if sensing is None or isinstance(sensing, PerfectSensing):
        check_seed(seed, dt)
        if any(touches_sensing(f) for f in faults):
            return _Sensor(network, dt, seed, faults)
        return _PerfectSensor(network, dt)
    if not isinstance(sensing, Sensing):
        return sensing.make(network, dt, seed, faults)  # type: ignore[no-any-return]
    check_seed(seed, dt)
    limits.check_latency_buffer(float(sensing.latency), dt, network.n)
    radius = network.range_radius
    beyond = np.flatnonzero(radius > sensing.sensing_range)
    if len(beyond):
        e = int(beyond[0])
        more = f" (and {len(beyond) - 1} more edges)" if len(beyond) > 1 else ""
        warnings.warn(f"constraint {network.constraints[e].label}: its radius "
                      f"{radius[e]:g} m is beyond Sensing.sensing_range "
                      f"{sensing.sensing_range:g} m{more}: its robots can break it without "
                      "seeing each other", SensingRangeWarning, stacklevel=2)
    sensor = _Sensor(network, dt, int(seed), faults, float(sensing.noise_std),
                     float(sensing.latency), float(sensing.loss_probability),
                     float(sensing.velocity_smoothing), float(sensing.sensing_range),
                     float(sensing.noise_per_metre))
    sensor.exact = sensing.exact and not any(touches_sensing(f) for f in faults)
    return sensor
