"""Robots driven through a reference point ahead of the axle: unicycles and cars (§V, §VI)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from .. import limits
from ..errors import InvalidInputError
from .robots import Kinematics, ModelStep, checked_commands, same_length, saturate

__all__ = ["CarLike", "Unicycle", "cone_projection", "integrate_arc", "reference_velocity"]


FloatArray = NDArray[np.float64]


def _heading_axes(theta: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Body axes ``e1 = (cosθ, sinθ)`` and ``e2 = (−sinθ, cosθ)`` (n, 2) of headings (n,)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c, s], axis=1), np.stack([-s, c], axis=1)


def reference_velocity(theta: FloatArray, v: FloatArray, omega: FloatArray,
                       reference_distance: float) -> FloatArray:
    """Velocity (n, 2) [m/s] of the point ``l`` ahead of the axle under ``(v, ω)``.

    .. math:: \\dot p = v\\,(\\cos\\theta, \\sin\\theta)
              + l\\,\\omega\\,(-\\sin\\theta, \\cos\\theta)

    (the kinematics of §V end: the reference point of a non-holonomic robot).

    Parameters
    ----------
    theta : ndarray (n,)
        Headings [rad].
    v : ndarray (n,)
        Forward speeds of the axle [m/s].
    omega : ndarray (n,)
        Turn rates [rad/s].
    reference_distance : float
        ``l`` [m].
    """
    theta, v, omega = same_length("reference_velocity", theta=theta, v=v, omega=omega)
    e1, e2 = _heading_axes(theta)
    return v[:, None] * e1 + reference_distance * omega[:, None] * e2


def integrate_arc(state: FloatArray, v: FloatArray, omega: FloatArray, t: float,
                  reference_distance: float) -> FloatArray:
    """Exact motion of a unicycle's reference point under constant ``(v, ω)`` for ``t`` [s].

    The axle moves on the arc of radius ``v/ω`` (a straight line when ``ω = 0``):

    .. math::
        a(t) = a_0 + v t\\,\\mathrm{sinc}(\\omega t/2)\\,
               (\\cos(\\theta_0 + \\omega t/2), \\sin(\\theta_0 + \\omega t/2)),
        \\qquad \\theta(t) = \\theta_0 + \\omega t,

    with ``a = p − l(cosθ, sinθ)`` the axle and ``p`` the reference point.

    Parameters
    ----------
    state : ndarray (n, 3)
        Reference points [m] and headings [rad] (``x, y, theta``).
    v, omega : ndarray (n,)
        Constant forward speed [m/s] and turn rate [rad/s].
    t : float
        Time [s].
    reference_distance : float
        ``l`` [m].

    Returns
    -------
    ndarray (n, 3)
        The state after ``t``.
    """
    state = np.asarray(state, dtype=float)
    if state.ndim != 2 or state.shape[1] < 3:
        raise InvalidInputError(f"integrate_arc: state must have shape (n, 3) (x, y, theta), "
                                f"got {state.shape}")
    _, v, omega = same_length("integrate_arc", theta=state[:, 2], v=v, omega=omega)
    theta0 = state[:, 2]
    half = 0.5 * omega * t
    # np.sinc(x) = sin(πx)/(πx): sin(half)/half, exact and smooth at ω = 0
    chord = v * t * np.sinc(half / np.pi)
    mid = theta0 + half
    theta1 = theta0 + omega * t
    out = np.empty_like(state)
    lc0, ls0 = np.cos(theta0), np.sin(theta0)
    lc1, ls1 = np.cos(theta1), np.sin(theta1)
    out[:, 0] = state[:, 0] + chord * np.cos(mid) + reference_distance * (lc1 - lc0)
    out[:, 1] = state[:, 1] + chord * np.sin(mid) + reference_distance * (ls1 - ls0)
    out[:, 2] = theta1
    if state.shape[1] > 3:
        out[:, 3:] = state[:, 3:]
    return out


def cone_projection(a: FloatArray, b: FloatArray, forward: FloatArray | float,
                    reverse: FloatArray | float) -> tuple[FloatArray, FloatArray]:
    """The nearest realisable body-frame velocity of a steering-limited robot.

    The realisable velocities are the forward cone ``|b| ≤ c_f·a`` and the reverse cone
    ``|b| ≤ c_r·(−a)`` (``a = u·e1`` forward, ``b = u·e2`` lateral [m/s]); a velocity
    outside both is moved to the nearest point of the cone on its side (forward where
    ``a ≥ 0``, else reverse), the cone edge at

    .. math:: \\ell = \\frac{|a| + c\\,|b|}{1 + c^2}, \\qquad (a, b) \\to
              (\\pm\\ell,\\; \\mathrm{sign}(b)\\,c\\,\\ell).

    A reverse ratio ``c_r < 0`` means no reverse cone: a velocity with ``a < 0`` then
    goes to the forward cone's nearest point (its edge, or 0 where it points more than
    90° away from it). Never longer than the velocity, and 0 only where it is.

    Parameters
    ----------
    a, b : ndarray (n,)
        Forward and lateral components [m/s].
    forward, reverse : float or ndarray (n,)
        ``c_f ≥ 0`` and ``c_r`` [dimensionless].

    Returns
    -------
    a, b : ndarray (n,)
        The realisable components [m/s].
    """
    if np.ndim(reverse) == 0 and np.ndim(forward) == 0:
        back = (a < 0) & (float(reverse) >= 0)
        c: Any = np.where(back, float(reverse), float(forward)) if back.any() else float(forward)
    else:
        cf = np.broadcast_to(np.asarray(forward, dtype=float), np.shape(a))
        cr = np.broadcast_to(np.asarray(reverse, dtype=float), np.shape(a))
        back = (a < 0) & (cr >= 0)
        c = np.where(back, cr, cf)
    sa = np.where(back, -1.0, 1.0)
    out = np.flatnonzero(np.abs(b) > c * sa * a)
    if not len(out):
        return a, b
    co = c[out] if np.ndim(c) else c
    ao, bo, so = a[out], b[out], sa[out]
    length = np.maximum((so * ao + co * np.abs(bo)) / (1.0 + co * co), 0.0)
    pa, pb = a.copy(), b.copy()
    pa[out] = so * length
    pb[out] = np.where(bo >= 0, 1.0, -1.0) * co * length
    return pa, pb


def _check_substep(value: Any, field: str) -> float:
    return v.real(value, field, positive=True)


class _ReferencePointModel:
    """Shared machinery of the non-holonomic models driven through their reference point.

    :meth:`linearise` is the instantaneous map from a commanded reference-point
    velocity to the model's inputs; subclasses give its limits (``_limit``, in the
    body frame) and their own inputs (``_inputs``). :meth:`step` runs that map as
    the robot's own low-level loop, every ``substep`` seconds inside the control
    period, and holds the inputs over each sub-step, integrated exactly
    (:func:`integrate_arc`). The heading ``theta`` is continuous (not wrapped).
    """

    reference_distance: float
    max_speed: float
    substep: float
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "theta")
    input_names: ClassVar[tuple[str, ...]]

    def _limit(self, a: FloatArray, b: FloatArray
               ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """The model's limits on a body-frame reference velocity (forward ``a``, lateral ``b``)."""
        raise NotImplementedError

    def _inputs(self, vel: FloatArray, om: FloatArray) -> FloatArray:
        """The model's own inputs (n, k) from ``(v, ω)``."""
        raise NotImplementedError

    def linearise(self, theta: FloatArray, u: FloatArray
                  ) -> tuple[FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
        """Feedback linearisation with the limits (§V end).

        .. math:: v = u\\cdot(\\cos\\theta, \\sin\\theta), \\qquad
                  \\omega = u\\cdot(-\\sin\\theta, \\cos\\theta)/l

        after the speed limit and with the model's other limits applied.

        Parameters
        ----------
        theta : ndarray (n,)
            Headings [rad].
        u : ndarray (n, 2)
            Commanded reference-point velocities [m/s].

        Returns
        -------
        v, omega : ndarray (n,)
            Forward speed [m/s] and turn rate [rad/s].
        inputs : ndarray (n, k)
            The model's own inputs (``input_names``).
        limited : ndarray of bool (n,)
            Whether a limit bound.
        """
        w, limited = saturate(np.asarray(u, dtype=float), self.max_speed)
        c, s = np.cos(theta), np.sin(theta)
        a = w[:, 0] * c + w[:, 1] * s
        b = w[:, 1] * c - w[:, 0] * s
        a, b, lim = self._limit(a, b)
        om = b / self.reference_distance
        return a, om, self._inputs(a, om), limited | lim

    def initial_state(self, positions: FloatArray, headings: FloatArray | None = None
                      ) -> FloatArray:
        """State (n, 3): reference points [m] and headings [rad] (0 where not given)."""
        q = np.asarray(positions, dtype=float)
        h = np.zeros(len(q)) if headings is None else np.asarray(headings, dtype=float)
        if h.shape != (len(q),) or not np.isfinite(h).all():
            raise InvalidInputError(f"{type(self).__name__}: headings must be {len(q)} finite "
                                    f"numbers [rad], got {h.tolist()}")
        return np.column_stack([q, h])

    def command(self, state: FloatArray, u: FloatArray, speed_factor: FloatArray | None = None
                ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """The instantaneous feedback linearisation of commands ``u`` (n, 2) [m/s].

        Parameters
        ----------
        state : ndarray (n, 3)
            Reference points [m] and headings [rad].
        u : ndarray (n, 2)
            Commanded reference-point velocities [m/s].
        speed_factor : ndarray (n,), optional
            Fault multipliers of the motion (1 = unaffected).

        Returns
        -------
        inputs : ndarray (n, k)
            The model's own inputs (``input_names``).
        velocity : ndarray (n, 2)
            The reference-point velocity those inputs produce [m/s]; equal to ``u``
            (times the factor) where no limit binds.
        limited : ndarray of bool (n,)
            Whether a limit bound.
        """
        theta = state[:, 2]
        vel, om, inputs, limited = self.linearise(theta, np.asarray(u, dtype=float))
        if speed_factor is not None:
            f = np.asarray(speed_factor, dtype=float)
            vel, om = vel * f, om * f
            inputs = self._scale_inputs(inputs, f)
        return inputs, reference_velocity(theta, vel, om, self.reference_distance), limited

    def _scale_inputs(self, inputs: FloatArray, factor: FloatArray) -> FloatArray:
        return inputs * factor[:, None]

    def step(self, state: FloatArray, u: FloatArray, dt: float,
             speed_factor: FloatArray) -> ModelStep:
        """Advance by ``dt`` [s] with ``u`` held; the linearisation runs every ``substep``.

        Each sub-step holds the inputs the linearisation gives at its start and moves
        the robot along the exact arc (:func:`integrate_arc`). ``velocity`` is the
        mean reference-point velocity over the period and ``inputs`` the mean of the
        model's inputs over its sub-steps.
        """
        u = checked_commands(self, state, u, dt)
        n_sub = limits.check_substeps(self, dt, self.substep)
        h = dt / n_sub
        ell = self.reference_distance
        w, limited = saturate(np.asarray(u, dtype=float), self.max_speed)
        f = np.asarray(speed_factor, dtype=float)
        theta = state[:, 2].copy()
        x, y = state[:, 0].copy(), state[:, 1].copy()
        c, s = np.cos(theta), np.sin(theta)
        inputs_sum = np.zeros((len(state), len(self.input_names)))
        for _ in range(n_sub):
            a, b, lim = self._limit(w[:, 0] * c + w[:, 1] * s, w[:, 1] * c - w[:, 0] * s)
            limited = limited | lim
            om = b / ell
            inputs_sum += self._scale_inputs(self._inputs(a, om), f)
            vel, om = a * f, om * f
            # the exact arc of integrate_arc, with the rotations composed from half angles
            half = 0.5 * om * h
            ch, sh = np.cos(half), np.sin(half)
            chord = vel * h * np.sinc(half / np.pi)
            cm, sm = c * ch - s * sh, s * ch + c * sh          # heading at mid-step
            c1, s1 = cm * ch - sm * sh, sm * ch + cm * sh      # heading at the end
            x += chord * cm + ell * (c1 - c)
            y += chord * sm + ell * (s1 - s)
            theta += om * h
            c, s = c1, s1
        out = state.copy()
        out[:, 0], out[:, 1], out[:, 2] = x, y, theta
        velocity = (out[:, :2] - state[:, :2]) / dt
        return ModelStep(out, velocity, inputs_sum / n_sub, limited)


@v.checked_arguments
@dataclass(frozen=True)
class Unicycle(_ReferencePointModel):
    """A unicycle (differential drive) driven through the point ``l`` ahead of its axle.

    The commanded reference-point velocity ``u`` is first scaled down to norm
    ``max_speed`` (as for the point robot), then feedback-linearised (§V end):

    .. math:: v = u\\cdot(\\cos\\theta, \\sin\\theta), \\qquad
              \\omega = u\\cdot(-\\sin\\theta, \\cos\\theta)/l,

    which makes the reference point move at exactly ``u``. When ``|ω|`` would exceed
    ``max_turn_rate`` the whole command is scaled down until it does not: the
    reference point keeps the commanded direction exactly, at a lower speed. Either
    way the velocity ``w`` it makes of ``u`` has ``u·w >= |w|²``, so a gradient law
    ``u = −k∇V`` (eqs. 3 and 4) still never increases ``V``.

    Parameters
    ----------
    reference_distance : float
        ``l`` > 0 [m], how far ahead of the axle the reference point is.
    max_speed : float
        Speed limit of the reference point [m/s] (it bounds ``|v|`` too).
    max_turn_rate : float
        Limit of ``|ω|`` [rad/s] (``inf``: none).
    substep : float
        Period of the robot's own low-level loop [s]: the linearisation is
        re-evaluated every ``substep`` inside a control period and its inputs held
        (integrated exactly) in between (0.01 s: a 100 Hz wheel-speed loop).

    Notes
    -----
    State columns ``x, y, theta`` (reference point [m], heading [rad]); inputs
    ``v`` [m/s], ``omega`` [rad/s].

    Examples
    --------
    >>> import qpformation as qf
    >>> robot = qf.Unicycle(max_turn_rate=1.0)
    >>> scenario = qf.scenarios.paper_line(robot=robot, duration=1.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching())
    >>> result.meta["input_names"]
    ['v', 'omega']
    """

    reference_distance: float = 0.15
    max_speed: float = 0.2
    max_turn_rate: float = 1.0
    substep: float = 0.01
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "theta")
    input_names: ClassVar[tuple[str, ...]] = ("v", "omega")

    def __post_init__(self) -> None:
        v.real(self.reference_distance, "Unicycle.reference_distance", positive=True)
        v.real(self.max_speed, "Unicycle.max_speed", positive=True)
        v.real(self.max_turn_rate, "Unicycle.max_turn_rate", positive=True, allow_inf=True)
        _check_substep(self.substep, "Unicycle.substep")

    @property
    def kinematics(self) -> Kinematics:
        """Speed and turn-rate limits, reference distance and low-level loop."""
        return Kinematics(self.max_speed, self.reference_distance, self.substep,
                          self.max_turn_rate)

    def _limit(self, a: FloatArray, b: FloatArray
               ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """Scale the whole command down where ``|ω| = |b|/l`` exceeds ``max_turn_rate``."""
        big = np.abs(b) > self.max_turn_rate * self.reference_distance
        if big.any():
            scale = np.where(big, self.max_turn_rate * self.reference_distance
                             / np.where(big, np.abs(b), 1.0), 1.0)
            a, b = a * scale, b * scale
        return a, b, big

    def _inputs(self, vel: FloatArray, om: FloatArray) -> FloatArray:
        return np.column_stack([vel, om])

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        return {"type": "Unicycle", "reference_distance": self.reference_distance,
                "max_speed": self.max_speed,
                "max_turn_rate": None if np.isinf(self.max_turn_rate) else self.max_turn_rate,
                "substep": self.substep}


_STANDING = 1e-12   # speed / max_speed at or below which a car counts as standing


@v.checked_arguments
@dataclass(frozen=True)
class CarLike(_ReferencePointModel):
    """A car (kinematic bicycle) driven through the point ``l`` ahead of its rear axle.

    The rear axle moves at speed ``v`` along the heading and turns at
    :math:`\\omega = v\\tan\\delta / L` (steering angle ``δ``, wheelbase ``L``). The
    commanded reference-point velocity ``u`` is scaled down to norm ``max_speed``
    and feedback-linearised as for the unicycle,
    :math:`v = u\\cdot e_1`, :math:`\\omega = u\\cdot e_2 / l`, then
    :math:`\\delta = \\arctan(\\omega L / v)`. The steering limit makes the
    reachable reference velocities a double cone about the heading,
    :math:`|u\\cdot e_2| \\le c\\,|u\\cdot e_1|` with
    :math:`c = l\\tan\\delta_{max}/L`; a command outside it is projected onto the
    nearest edge of the cone (forward if ``u·e1 >= 0``, else reverse), which is
    the reachable velocity nearest to ``u`` and the direction nearest to it, and
    the steering sits at its limit. The projection ``w`` of ``u`` has
    ``u·w = |w|²``, so a gradient law ``u = −k∇V`` (eqs. 3 and 4) still never
    increases ``V``, and ``w ≠ 0`` whenever ``u ≠ 0``.

    Parameters
    ----------
    wheelbase : float
        ``L`` > 0 [m].
    reference_distance : float
        ``l`` > 0 [m], distance of the reference point ahead of the rear axle.
    max_speed : float
        Speed limit of the reference point [m/s] (it bounds ``|v|`` too).
    max_steering_angle : float
        ``δ_max`` in ``(0, π/2)`` [rad].
    substep : float
        Period of the robot's own low-level loop [s] (see :class:`Unicycle`).

    Notes
    -----
    State columns ``x, y, theta``; inputs ``v`` [m/s] and ``steering`` [rad].

    Examples
    --------
    >>> import qpformation as qf
    >>> car = qf.CarLike(wheelbase=0.3, reference_distance=0.15, max_speed=0.2)
    >>> scenario = qf.scenarios.paper_line(robot=car, duration=1.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching(gain=1.0))
    >>> result.meta["input_names"]
    ['v', 'steering']
    """

    wheelbase: float = 0.3
    reference_distance: float = 0.15
    max_speed: float = 0.2
    max_steering_angle: float = 0.6
    substep: float = 0.01
    state_names: ClassVar[tuple[str, ...]] = ("x", "y", "theta")
    input_names: ClassVar[tuple[str, ...]] = ("v", "steering")

    def __post_init__(self) -> None:
        v.real(self.wheelbase, "CarLike.wheelbase", positive=True)
        v.real(self.reference_distance, "CarLike.reference_distance", positive=True)
        v.real(self.max_speed, "CarLike.max_speed", positive=True)
        d = v.real(self.max_steering_angle, "CarLike.max_steering_angle")
        if not 0 < d < math.pi / 2:
            raise InvalidInputError(
                f"CarLike.max_steering_angle must be in (0, π/2) [rad], got {d}")
        _check_substep(self.substep, "CarLike.substep")

    @property
    def cone(self) -> float:
        """``c = l tan δ_max / L``: the reachable lateral-to-forward ratio."""
        return self.reference_distance * math.tan(self.max_steering_angle) / self.wheelbase

    @property
    def kinematics(self) -> Kinematics:
        """Speed limit, reference distance, low-level loop and steering cone."""
        return Kinematics(self.max_speed, self.reference_distance, self.substep,
                          math.inf, self.cone)

    def _limit(self, a: FloatArray, b: FloatArray
               ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """Project onto the reachable double cone ``|b| <= c|a|`` where outside it."""
        c = self.cone
        pa, pb = cone_projection(a, b, c, c)
        return pa, pb, np.abs(b) > c * np.abs(a)

    def _inputs(self, vel: FloatArray, om: FloatArray) -> FloatArray:
        """``(v, δ)`` with :math:`\\delta = \\arctan(\\omega L / v)` (0 when standing).

        A car whose speed is at most ``1e-12 × max_speed`` is standing:
        the ratio ``ω/v`` of two rounding residues (a command of norm 1e-19 m/s
        projected onto the steering cone reads ``±δ_max``) is no steering angle.
        """
        moving = np.abs(vel) > _STANDING * self.max_speed
        ratio = om * self.wheelbase / np.where(moving, vel, 1.0)
        steer = np.where(moving, np.arctan(ratio), 0.0)
        return np.column_stack([vel, np.clip(steer, -self.max_steering_angle,
                                             self.max_steering_angle)])

    def _scale_inputs(self, inputs: FloatArray, factor: FloatArray) -> FloatArray:
        out = inputs.copy()
        out[:, 0] *= factor                       # the speed scales, the steering does not
        return out

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        return {"type": "CarLike", "wheelbase": self.wheelbase,
                "reference_distance": self.reference_distance, "max_speed": self.max_speed,
                "max_steering_angle": self.max_steering_angle, "substep": self.substep}
