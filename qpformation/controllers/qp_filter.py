"""The per-robot QP safety filter, on the same protocol as the closed-form law.

Every robot, every step, from its own view only, solves

.. math::
    \\min_u \\tfrac12\\|u - u_0\\|^2 \\quad\\text{s.t.}\\quad
    a_c\\cdot u \\le b_c \\;(\\text{its constraint rows}),\\quad
    \\nabla\\phi\\cdot u \\le 0 \\;(\\text{CRITICAL, eq. 6}),

with ``u_0`` the SAFE law (eq. 3). :mod:`qpformation.qp.problem` builds the rows of
either condition (``safety="paper"``: ``ġ ≤ 0`` on active constraints;
``safety="sampled"``: the sampled-time condition), :func:`qpformation.qp.solve_batch`
solves them with the one relaxation ladder, for every backend.

**UNSAFE robots** (``safety="paper"``) keep ``u_nom`` = the SAFE law as the nominal,
with their safety rows hard and the recovery rate ``b_c = −κ g_c`` (and no positivity
row: eq. 4 ignores ``φ``): the robot does only what it takes to bring ``g`` back at
rate ``κ`` while still following its potential as far as the rows allow.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import InfeasibleQP, InvalidInputError, SampledFixedPointWarning, SolverError
from ..laws import motion_deviation, team_terms
from ..model.collisions import close_pairs, sidestep
from ..model.modes import Mode
from ..model.network import Network
from ..model.views import Views
from ..qp.backends import Backend, solve_batch
from ..qp.cones import BLOCKED, turning_batch, with_cone
from ..qp.ladder import check_policy
from ..qp.options import FilterOptions
from ..qp.registry import make_backend
from ..qp.rows import RowPlan, assemble, check_sampled_scope, row_plan
from ..qp.sampled import motion_bounds, needs_scale, onto_cone, sampled_scale
from .base import ControlOutput, refuse_collisions, step_info

__all__ = ["QPSafetyFilter"]

FloatArray = NDArray[np.float64]

_CRITICAL = int(Mode.CRITICAL)   # a plain int: comparing an array with an IntEnum is slow


@v.checked_arguments
class QPSafetyFilter:
    """The QP safety filter: one small QP per robot per step (``docs/design.md``).

    Parameters
    ----------
    gain : float
        ``k`` [1/s] of the nominal SAFE law (eq. 3).
    backend : {"exact", "osqp", "cvxpy", "qpsolvers"}
        QP backend (``"cvxpy:SOLVER"`` / ``"qpsolvers:SOLVER"`` accepted). ``"exact"``
        solves all robots of a step at once (vectorised closed form).
    solver : str, optional
        Solver of the ``cvxpy`` (default ``CLARABEL``) or ``qpsolvers`` (default
        ``daqp``) backend.
    safety : {"paper", "sampled"}
        ``"paper"`` (default): the paper's condition, ``ġ_c ≤ b_c`` on every active
        constraint with the neighbour held still, and eq. 6's positivity row. Its
        closed-form twin is ``ClosedFormSwitching(alpha="minimal")``: with one active
        constraint the optimum is eq. 5 with ``α* = λ/k``, the smallest ``α`` that
        keeps ``ġ ≤ 0`` (on eq. 6's bound where ``∇φ`` and ``∇g`` are antiparallel,
        and above 1 where the push is large). It keeps ``g ≤ 0`` on the paper's line
        but not in general: the constraint's other robot moves too, and the sampled
        step overshoots (``docs/measurements.md``, *The Monte Carlo*, has the rates).
        ``"sampled"``: safe in sampled time for point robots, unicycles, cars and
        mixed teams; see Notes.
    gamma : float
        ``γ ∈ (0, 1]`` of the sampled condition ``g(k+1) ≤ (1−γ)g(k)``
        [dimensionless] (``safety="sampled"``). :meth:`reset` warns
        (:class:`~qpformation.errors.SampledFixedPointWarning`) where the rows' fixed
        point ``g* = −2L·dt²·v²/γ`` lies below a constraint's threshold ``δ``.
    margin : float
        ``ε ≥ 0`` [m] (``safety="sampled"``): range constraints are kept with radius
        ``r − ε`` in each robot's view, collision constraints with ``ĝ + 2ε‖ê‖`` and the
        row ``∇ĝ·u + 2ε‖u‖`` (obstacles need nothing: own positions are exact); covers
        view errors up to ``ε`` (see Notes).
    give : float
        ``≥ 0`` [m] (``safety="sampled"``): the keeper (target) of each range constraint
        holds it with radius ``r − give``, its source with ``r``. A follower pressed
        against an obstacle with its leader beyond it, both at the range limit, is held
        by two nearly opposite rows; with give it can slide round the obstacle and its
        leader closes up behind it (``docs/design.md``, *Worlds with obstacles*; measured on
        ``forest`` in ``docs/measurements.md``).
        Less than ``r − r_c`` of every range constraint, and every range edge's
        set-points must lie inside ``r − give − margin``. A keeper in recovery of its
        give is asked to close in at half the rate it can
        (:func:`~qpformation.qp.sampled_bound`), so it never freezes. The guarantee is
        unchanged; in open space it only slows the team, so it is off by default.
    neighbour_motion : {"static", "estimate"}
        ``b_c = 0`` (the paper's ``ġ ≤ 0`` with the neighbour held still) or
        ``b_c = −∂g/∂q_source · v̂_source`` (its estimated velocity);
        ``safety="paper"`` only.
    recovery_rate : float
        ``κ`` [1/s]: ``b_c −= κ g_c`` for a violated constraint (``safety="paper"``).
    slack_weight : float
        Weight ``w`` of the positivity row's slack when relaxed.
    on_infeasible : {"relax", "raise", "stop"}
        After the positivity row is relaxed, a still infeasible QP has its negative
        rates relaxed to 0 (``"relax"``), raises :class:`~qpformation.InfeasibleQP`
        naming the robot and rows (``"raise"``), or commands zero (``"stop"``).
    feedforward : bool
        Add the leader's estimated velocity to ``u_nom``.
    nominal : callable, optional
        ``nominal(views, t) -> (n, 2)`` commands [m/s] to filter in place of the SAFE
        law (a learned policy, a planner, a joystick). Modes, rows and both
        guarantees are unchanged: the rows do not depend on the nominal.
    name : str, optional
        Label (default ``"qp-BACKEND"``).
    **solver_options
        Passed to the backend untouched (e.g. OSQP settings).

    Notes
    -----
    **The speed limit** is the robot model's saturation by norm; no speed row enters
    the QP. A robot with no row is not filtered: its command is eq. 3's, the same as
    the closed-form law's, and the model saturates both alike. Saturation keeps the
    command's direction and keeps every row with ``b_c ≥ 0`` (the static rows of
    ``"paper"`` on constraints not yet violated).

    **The sampled guarantee** (``safety="sampled"``). For point robots with
    speed limit ``v``, the period ``dt`` given to :meth:`reset`, and constraints whose
    joint Hessian in both robots' positions is bounded above, ``∇²g ⪯ 2L·I`` (``L`` the
    constraint's curvature bound): if every constraint has ``g ≤ 0`` at step ``k`` and
    the views are exact, every constraint has ``g ≤ 0`` at step ``k+1``, whatever subset
    of robots is stopped, slowed or failed. Proof: each constraint is kept by both its
    robots (the source needs its view of the target, ``Views.target``). Robot ``i`` of
    constraint ``c`` (other robot ``j``) commands a ``u_i`` with ``Q_i(u_i) = ĝ + 2dt
    ∇_iĝ·u_i + 2L dt²‖u_i‖² ≤ T_c ≤ 0``, ``T_c = min(0, (1−γ)ĝ) − ε_num``: the QP's row
    implies it for ``‖u‖ ≤ v``, and the command is then scaled back along its ray to the
    largest ``s ≤ 1`` at which it holds exactly (``info["scale"]``). The robot moves
    ``a_i = σ u_i`` with ``σ ∈ [0, 1]`` (faults, saturation); ``Q_i`` is a convex
    quadratic with ``Q_i(0) = g ≤ 0``, so ``Q_i(σu_i) ≤ 0``; likewise for ``j``. With the
    joint displacement ``h = (dt a_i, dt a_j)`` and the Hessian bound,
    ``g(k+1) ≤ g + ∇g·h + L‖h‖² = ½Q_i(a_i) + ½Q_j(a_j) ≤ 0``. A robot whose QP is
    infeasible is relaxed (its command then scaled back as well, down to 0 if need be),
    and ``u = 0`` satisfies the condition; a backend that gives up on a QP has it
    decided by the exact solution (status ``DECIDED_EXACTLY``). ``ε_num``
    (:func:`~qpformation.qp.rounding_margin`) covers the rounding of ``q + dt·u`` at any
    coordinate magnitude. **Noise:** with ``margin = ε`` and view errors of the
    neighbour's position at most ``ε`` (own positions exact, as the simulator's sensing
    has them), the same holds: ``‖d + 2dt u‖ ≤ ‖d̂ + 2dt u‖ + ε ≤ r``; for a collision
    constraint the margin bounds the true tangent-plane rows by the viewed ones
    (``docs/design.md``, *Worlds with obstacles*). The margin is a bound on view errors, not on a
    noise law: Gaussian noise of standard deviation ``σ`` per coordinate exceeds ``ε``
    with probability ``exp(−ε²/2σ²)`` per view and step (``ε = 4σ``: 3.4e-4), so over a
    run of ``T`` steps and ``V`` views some view exceeds it with probability
    ``1 − (1 − p)^{TV}``; latency ``τ`` adds at most ``v·τ``.

    **Robots that turn.** A unicycle's or car's reference point moves along arcs within
    a step (its own loop holds ``(v, ω)`` between sub-steps): its step is ``τw + e``
    with ``τ ∈ [0, dt]`` and ``‖e‖ ≤ τ‖w‖ρ``
    (:func:`~qpformation.qp.sampled.motion_bounds`), which the rows take in as
    ``λ' = λ + (‖∇ĝ‖ + λ)ρ`` and ``L' = L(1 + ρ)²``; the proof above then holds on the
    model's own motion, each robot with its own speed limit and ``ρ`` (a mixed team).
    A car is commanded only inside the cone of velocities it realises through the
    whole step (forward, or in reverse with the cone narrowed by how far its heading
    turns), and a car that every command of that cone would push over a row is tried
    in its other cone, so that it turns instead of standing still for good
    (``docs/design.md``, *Robots that turn*). A model that gives no
    :class:`~qpformation.model.robots.Kinematics` is refused.

    ``ControlOutput.info`` holds per-robot arrays (n,): ``status``
    (:class:`~qpformation.qp.QPStatus`), ``relaxed`` (bool), ``stopped`` (bool),
    ``rows`` (rows of the robot's QP), ``solve_time`` [s] (for ``exact``: the batch
    time shared equally by the robots that had a QP), and with ``"sampled"``
    ``scale`` (the scale-back factor, 1 when the QP's optimum kept the condition),
    and ``deviation``, ``‖sat(u) − sat(u_nom)‖²`` [m²/s²] (saturated by norm to the
    speed limit: the price of safety of the robot's motion).
    ``ControlOutput.alpha`` is ``λ/k`` of the nearest constraint row's dual for
    CRITICAL robots (eq. 5's ``α*`` with ``"paper"``), NaN otherwise.

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.QPSafetyFilter(gain=1.0, safety="sampled"))
    >>> bool(result.constraint_values.max() <= 0.0)     # every g <= 0 at every sample
    True
    """

    def __init__(self, gain: float = 1.0, backend: str = "exact", solver: str | None = None,
                 safety: str = "paper", gamma: float = 0.5, margin: float = 0.0,
                 give: float = 0.0,
                 neighbour_motion: str = "static", recovery_rate: float = 1.0,
                 slack_weight: float = 1e4, on_infeasible: str = "relax",
                 feedforward: bool = False, nominal: Callable[..., Any] | None = None,
                 name: str | None = None, **solver_options: Any):
        try:
            self.options = FilterOptions(
                gain=v.real(gain, "QPSafetyFilter.gain", positive=True), safety=safety,
                gamma=gamma, margin=margin, give=give, neighbour_motion=neighbour_motion,
                recovery_rate=recovery_rate, feedforward=feedforward,
                slack_weight=slack_weight)
        except InvalidInputError as exc:
            raise type(exc)(f"QPSafetyFilter.{exc}") from None
        check_policy(on_infeasible, "QPSafetyFilter")
        if not isinstance(backend, str):
            raise InvalidInputError(f"QPSafetyFilter.backend must be a name, got {backend!r}")
        if name is not None and (not isinstance(name, str) or not name):
            raise InvalidInputError(f"QPSafetyFilter.name must be a non-empty string, "
                                    f"got {name!r}")
        if nominal is not None and not callable(nominal):
            raise InvalidInputError(f"QPSafetyFilter.nominal must be a callable "
                                    f"nominal(views, t) -> (n, 2), got {nominal!r}")
        self.nominal = nominal
        kind, _, suffix = backend.partition(":")
        self.backend = kind
        self.solver = solver if solver is not None else (suffix or None)
        self.on_infeasible = on_infeasible
        self.solver_options = dict(solver_options)
        self.name = name or (f"qp-{kind}" + (f":{self.solver}" if self.solver else ""))
        # fail early on a missing backend or a bad solver name
        self._backend: Backend = make_backend(kind, self.solver, **self.solver_options)
        self._net: Network | None = None
        self._dt: float | None = None
        self._plan: RowPlan | None = None

    @property
    def gain(self) -> float:
        """``k`` [1/s]."""
        return self.options.gain

    @property
    def safety(self) -> str:
        """``"paper"`` or ``"sampled"``."""
        return self.options.safety

    def params(self) -> dict[str, Any]:
        """The parameters, JSON-able (stored in a run's metadata)."""
        o = self.options
        return {"gain": o.gain, "backend": self.backend, "solver": self.solver,
                "safety": o.safety, "gamma": o.gamma, "margin": o.margin, "give": o.give,
                "neighbour_motion": o.neighbour_motion, "recovery_rate": o.recovery_rate,
                "slack_weight": o.slack_weight, "on_infeasible": self.on_infeasible,
                "feedforward": o.feedforward,
                "nominal": None if self.nominal is None else getattr(
                    self.nominal, "__name__", type(self.nominal).__name__),
                "solver_options": {k: val for k, val in self.solver_options.items()
                                   if isinstance(val, (int, float, str, bool))}}

    def __repr__(self) -> str:
        return f"QPSafetyFilter({', '.join(f'{k}={val!r}' for k, val in self.params().items())})"

    def reset(self, network: Network, dt: float) -> None:
        """Prepare for a run: fresh per-robot solver objects for a new network.

        Raises
        ------
        QPFormationError
            ``safety="sampled"`` on a scenario it cannot guarantee: a robot model with
            no :class:`~qpformation.model.robots.Kinematics`, a car whose own loop
            lets its heading overshoot within a sub-step (``v·h > 2l``), a constraint
            with no curvature bound, or ``margin > 0`` with a constraint whose
            ``view_margin`` is unknown (a user's :class:`~qpformation.ConvexConstraint`).
        """
        dt = v.real(dt, "QPSafetyFilter: dt", positive=True)
        if network is self._net and dt == self._dt:
            return
        if self.options.safety == "sampled":
            _check_sampled(network, self.options, dt)
            _warn_fixed_point(network, self.options, dt)
        else:
            refuse_collisions(self, network)
        plan = row_plan(network, self.options, dt)
        if network.collisions is not None:
            network.collisions.check_sensing(dt, plan.reach, self.options.margin)
        self._dt = dt
        self._net = network
        self._plan = plan
        if self.backend != "exact":
            self._backend = make_backend(self.backend, self.solver, **self.solver_options)

    def compute(self, network: Network, views: Views, nominal: Any = None) -> ControlOutput:
        """Each robot's QP from its local view; all robots at once with ``exact``.

        Parameters
        ----------
        network : Network
        views : Views
        nominal : array (n, 2), optional
            Commands [m/s] to filter at this step, in place of the filter's own
            nominal (the SAFE law or its ``nominal`` callable).
        """
        net, opts = network, self.options
        if self._net is not network:
            if self._dt is None and opts.safety == "sampled":
                raise InvalidInputError(
                    "QPSafetyFilter(safety='sampled').compute: call reset(network, dt) "
                    "first: its rows are for the sampled system of that control period "
                    "dt [s]")
            self.reset(network, self._dt if self._dt is not None else 1.0)
        terms = team_terms(net, views, opts.gain, opts.feedforward)
        if nominal is not None:
            terms = replace(terms, u_nom=_checked(nominal, net, views.t,
                                                  "QPSafetyFilter.compute: nominal"))
        elif self.nominal is not None:
            terms = replace(terms, u_nom=_nominal(self.nominal, net, views))
        pairs = None
        if net.collisions is not None and self._plan is not None:
            pairs = close_pairs(views.own, self._plan.collision_radius)   # neighbour search
            if net.collisions.sidestep > 0:                        # the liveness rule
                terms = replace(terms, u_nom=sidestep(terms.u_nom, views.own, pairs,
                                                      net.collisions))
        batch = assemble(net, terms, opts, views, self._dt, plan=self._plan, pairs=pairs)
        n = net.n
        u = terms.u_nom.copy()
        status = np.zeros(n, dtype=np.int8)
        nrows = np.zeros(n, dtype=np.int16)
        stime = np.zeros(n)
        alpha = np.full(n, np.nan)
        deviation = np.zeros(n)                  # 0 exactly where eq. 3 is left alone
        scale = np.ones(n) if opts.safety == "sampled" else None
        rows = batch.rows_of
        cones = batch.sampled.cones if batch.sampled is not None else None
        reference = terms.u_nom
        if cones is not None and batch.sampled is not None and batch.sampled.nominal is not None:
            # a car is commanded only what it realises: with no row, its nominal motion
            steers = np.asarray(self._plan.motion.steers)  # type: ignore[union-attr]
            reference = terms.u_nom.copy()
            reference[steers] = batch.sampled.nominal[steers]
            u[steers] = reference[steers]
        speed: Any = (net.max_speed if np.all(net.max_speeds == net.max_speed)
                      else np.asarray(net.max_speeds))
        if batch.size:
            try:
                sol = solve_batch(batch, self._backend, self.on_infeasible, opts.slack_weight,
                                  net)
            except (SolverError, InfeasibleQP) as exc:
                raise type(exc)(f"at t = {views.t:g} s, {exc}",
                                **_error_fields(exc)) from exc
            x = sol.x
            if scale is not None:
                vb = speed if np.ndim(speed) == 0 else speed[rows]
                if cones is not None and cones[0].any():
                    x, s, sol = self._cars(batch, x, sol, vb)
                else:
                    s = self._scaled(batch, x, vb)
                    x = x * s[:, None]
                scale[rows] = s
            u[rows] = x
            status[rows] = sol.status
            nrows[rows] = batch.row_counts()
            stime[rows] = sol.solve_time
            # α* = λ/k of the nearest constraint row (largest g) for CRITICAL robots (eq. 5)
            alpha[rows] = np.where(batch.modes == _CRITICAL,
                                   batch.nearest_dual(sol.z) / opts.gain, np.nan)
            deviation[rows] = motion_deviation(
                x, reference.take(rows, axis=0), speed if np.ndim(speed) == 0 else speed[rows])
        info = step_info(status, nrows, stime, deviation, scale)
        return ControlOutput(u, terms.modes, alpha, terms.g, terms.active, info)

    def _cars(self, batch: Any, x: FloatArray, sol: Any, speed: Any
              ) -> tuple[FloatArray, FloatArray, Any]:
        """Each car's command inside a cone it realises, and not blocked if it can turn.

        A car's QP was solved without its cone rows. Where the optimum leaves the
        cone its nominal chose (beyond rounding), or is shorter than
        :data:`~qpformation.qp.cones.BLOCKED` of its nominal motion, it is solved again
        with that cone's rows (:func:`~qpformation.qp.cones.with_cone`) and, in the same
        call, in its other cone with the turn as nominal
        (:func:`~qpformation.qp.cones.turning_batch`); it keeps the first unless that is
        blocked and the turn moves it further. Every car's command is then moved onto
        its cone to the last bit (:func:`~qpformation.qp.sampled.onto_cone`).
        Returns the commands, their scale-back factors and the solution.
        """
        steers, heading, side, ratio = batch.sampled.cones
        x = np.where(np.isfinite(x), x, 0.0) if not np.isfinite(x).all() else x.copy()
        car = np.flatnonzero(steers)
        th = heading[car]
        a = x[car, 0] * np.cos(th) + x[car, 1] * np.sin(th)
        b = x[car, 1] * np.cos(th) - x[car, 0] * np.sin(th)
        outside = np.abs(b) > ratio[car] * side[car] * a + 1e-9 * np.hypot(a, b)
        x[car] = onto_cone(x[car], th, side[car], ratio[car])
        s = self._scaled(batch, x, speed)
        nominal = np.hypot(batch.u_nom[car, 0], batch.u_nom[car, 1])
        moved = np.hypot(x[car, 0], x[car, 1]) * s[car]
        redo = car[outside | ((nominal > 0) & (moved < BLOCKED * nominal))]
        if not len(redo):
            return x * s[:, None], s, sol
        parts = [with_cone(batch, redo, side[redo], ratio[redo])]
        assert self._plan is not None and self._plan.motion is not None
        turn = turning_batch(batch, redo, self._plan.motion)
        if turn is not None:
            parts.append(turn[0])
        both = parts[0].stack(parts) if len(parts) > 1 else parts[0]
        again = solve_batch(both, self._backend, self.on_infeasible,
                            self.options.slack_weight, self._net)
        assert both.sampled is not None and both.sampled.cones is not None
        cones = both.sampled.cones
        xa = np.where(np.isfinite(again.x), again.x, 0.0)
        xa = onto_cone(xa, cones[1], cones[2], cones[3])
        every = redo if turn is None else np.concatenate([redo, turn[1]])
        sa = self._scaled(both, xa, speed if np.ndim(speed) == 0 else speed[every])
        moved = np.hypot(xa[:, 0], xa[:, 1]) * sa
        k = len(redo)
        pick = np.arange(k)                          # the nominal's cone
        if turn is not None:
            where = np.full(batch.size, -1)
            where[turn[1]] = k + np.arange(len(turn[1]))
            alt = where[redo]
            better = (alt >= 0) & (moved[:k] < BLOCKED * np.hypot(
                batch.u_nom[redo, 0], batch.u_nom[redo, 1]))
            better &= moved[np.maximum(alt, 0)] > moved[:k]
            pick = np.where(better, alt, pick)
        x[redo], s[redo] = xa[pick], sa[pick]
        status, z, times = sol.status.copy(), sol.z.copy(), sol.solve_time.copy()
        status[redo] = again.status[pick]
        width = min(z.shape[1], again.z.shape[1]) - 1
        z[redo, :width] = again.z[pick, :width]          # the constraint rows' duals
        z[redo, -1] = again.z[pick, -1]                  # and the positivity row's
        times[redo] += again.solve_time[pick]
        return x * s[:, None], s, replace(sol, x=x, z=z, status=status, solve_time=times)

    def _scaled(self, batch: Any, x: FloatArray, speed: Any) -> FloatArray:
        """The scale-back factors (k,) of ``x``, computed where a row could need one."""
        s = np.ones(len(x))
        need = np.flatnonzero(needs_scale(batch, x, speed))
        if len(need):
            s[need] = sampled_scale(batch.take(need), x[need])
        return s


def _error_fields(exc: Exception) -> dict[str, Any]:
    """The extra fields of an :class:`~qpformation.InfeasibleQP` (robot, rows) to keep."""
    if isinstance(exc, InfeasibleQP):
        return {"robot": exc.robot, "rows": exc.rows}
    return {}


def _nominal(fn: Callable[..., Any], network: Network, views: Views) -> FloatArray:
    """The user's nominal commands (n, 2) [m/s], checked, naming the culprit."""
    return v.user_call(fn, "QPSafetyFilter.nominal", (views, views.t), (network.n, 2),
                       rows=network.robots)


def _checked(raw: Any, network: Network, t: float, what: str) -> FloatArray:
    """Nominal commands (n, 2) [m/s] at ``t`` [s], checked; ``what`` opens the message."""
    return v.real_array(raw, f"{what} (t = {t})", (network.n, 2), rows=network.robots,
                        verb="got")


def _check_sampled(network: Network, opts: FilterOptions, dt: float) -> None:
    """Refuse what the sampled guarantee does not cover, naming the culprit."""
    check_sampled_scope(network, "QPSafetyFilter", dt)
    if opts.margin > 0:
        for c in network.constraints:
            if c.view_margin(opts.margin) is None:
                raise InvalidInputError(
                    f"QPSafetyFilter(margin={opts.margin}): constraint {c.label} "
                    f"({type(c).__name__}) does not say how a view error changes its g "
                    "(Constraint.view_margin); the margin applies to range, obstacle and "
                    "collision constraints")
        small = np.flatnonzero(network.range_radius <= opts.margin)
        if len(small):
            c = network.constraints[int(small[0])]
            raise InvalidInputError(
                f"QPSafetyFilter(margin={opts.margin}): constraint {c.label} has radius "
                f"{network.range_radius[small[0]]} <= margin")
    if opts.give > 0:
        for c in network.constraints:
            try:
                extra = c.give_margin(opts.give)
            except InvalidInputError as exc:
                raise InvalidInputError(f"QPSafetyFilter(give={opts.give}): {exc}") from None
            if extra == 0.0:
                continue
            if opts.margin > 0:                          # both tighten the keeper's ĝ
                vm = c.view_margin(opts.margin)
                extra += vm.constant if vm is not None else 0.0
            if extra >= -c.delta:          # the keeper's limit at or inside r_c
                raise InvalidInputError(
                    f"QPSafetyFilter(give={opts.give}, margin={opts.margin}): constraint "
                    f"{c.label} would be held inside its critical region (g + {extra:g} "
                    f">= 0 at g = δ = {c.delta:g}); give and margin together must stay "
                    "within its critical band r − r_c")
        _check_give_setpoints(network, opts)


def _check_give_setpoints(network: Network, opts: FilterOptions) -> None:
    """Refuse a give that leaves a range edge's set-point separation at or beyond ``r − give``.

    Such a keeper would be in recovery at its own set-point for good and the team
    would creep; the separations come from the formation's offsets alone.
    """
    n = network.n
    rel = np.zeros((n, 2))
    for _ in range(n):                                   # set-points relative to the lead
        nxt = np.where(network.is_lead[:, None], 0.0, rel[network.leader] + network.offset)
        if np.array_equal(nxt, rel):
            break
        rel = nxt
    radius = network.range_radius
    sep = np.linalg.norm(rel[network.target] - rel[network.source], axis=1)
    limit = radius - opts.give - opts.margin
    bad = np.flatnonzero(np.isfinite(radius) & (sep >= limit))
    if len(bad):
        e = int(bad[0])
        c = network.constraints[e]
        raise InvalidInputError(
            f"QPSafetyFilter(give={opts.give}, margin={opts.margin}): the set-points of "
            f"constraint {c.label} are {sep[e]:.4g} m apart, not inside r − give − margin = "
            f"{limit[e]:.4g} m, so its keeper would hold it in recovery at its own set-point; "
            "use a smaller give or move the offsets")


def _warn_fixed_point(network: Network, opts: FilterOptions, dt: float) -> None:
    """Warn (:class:`~qpformation.SampledFixedPointWarning`) where ``g*`` lies below ``δ``."""
    if network.m == 0:
        return
    mb = motion_bounds(network, dt)
    reach = (mb.speed * (1.0 + mb.arc)) ** 2                   # v²(1 + ρ)² of each robot
    v2 = np.maximum(reach[network.source], reach[network.target])
    fixed = -2.0 * network.curvature * dt * dt * v2 / opts.gamma
    deep = np.flatnonzero(np.isfinite(fixed) & (fixed < network.delta))
    if len(deep):
        e = int(deep[0])
        more = f" (and {len(deep) - 1} more edges)" if len(deep) > 1 else ""
        warnings.warn(
            f"QPSafetyFilter(safety='sampled', gamma={opts.gamma}): constraint "
            f"{network.constraints[e].label} is held at g <= g* = −2L·dt²·v²/γ = "
            f"{fixed[e]:.4g}, deeper than its threshold δ = {network.delta[e]:.4g}{more}: "
            "its robots may move outwards only in its safe region and the team can crawl; "
            "a larger gamma or a smaller dt avoids it", SampledFixedPointWarning,
            stacklevel=4)
