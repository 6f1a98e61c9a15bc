"""The centralised barrier-certificate baseline: one team QP per step (docs/design.md).

Not decentralised: it reads every robot's true position (``Views.own``) and decides
every robot's command at once. It is the reference that answers what deciding per
robot costs (:class:`~qpformation.QPSafetyFilter`): in safety, in deviation from the
nominal command, and in time to goal.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import InvalidInputError, InvalidTypeError
from ..laws import motion_deviation, team_terms
from ..model.constraints import RangeConstraint
from ..model.graphs import ConstraintGraph, FormationGraph
from ..model.modes import Mode
from ..model.network import Network
from ..model.views import Views, perfect_views
from ..qp.ladder import check_policy
from ..qp.options import SAFETY
from ..qp.registry import backend_kind, make_team_solver
from ..qp.rows import check_sampled_scope
from ..qp.status import QPStatus
from ..qp.team import (
    SPEED_LIMITS,
    CentralProblem,
    TeamGraph,
    build_central,
    central_scale,
)
from ..qp.team_solvers import TeamSolver, solve_central
from .base import ControlOutput, refuse_collisions, refuse_nominal, step_info

__all__ = ["CentralisedQP", "central_optimum"]

FloatArray = NDArray[np.float64]
_CRITICAL = int(Mode.CRITICAL)


#: Options of the per-robot filter (:class:`~qpformation.QPSafetyFilter`) that the team QP
#: does not take; refused by name rather than passed on to the solver as its settings.
_FILTER_ONLY = frozenset({"give", "margin", "neighbour_motion", "feedforward", "nominal"})


@v.checked_arguments
class CentralisedQP:
    """One QP over every robot's command per step; **not decentralised**.

    .. math::
        \\min_{u_1..u_n} \\sum_i \\tfrac12\\|u_i - \\bar u_i\\|^2 \\quad\\text{s.t.}\\quad
        \\partial_s g_c\\cdot u_s + \\partial_t g_c\\cdot u_t \\le b_c,\\quad
        \\hat a_{\\phi,i}\\cdot u_i \\le 0 \\;(\\text{CRITICAL}),\\quad u_i \\in V_i,

    with ``ū_i`` eq. 3 (``−k∇φ_i``) saturated by norm to the speed limit ``v`` and
    ``V_i`` the speed limit inside the QP (see :mod:`qpformation.qp.central`). It
    reads the whole team's true positions (``Views.own``) and none of the per-robot
    views: a central computer that knows where every robot is.

    Parameters
    ----------
    gain : float
        ``k`` [1/s] of eq. 3.
    safety : {"paper", "sampled"}
        ``"paper"``: ``ġ_c ≤ −κ g_c₊`` with both robots' terms on every active
        constraint, and eq. 6's positivity row of every CRITICAL robot.
        ``"sampled"``: the joint sampled-time condition
        ``g(k+1) ≤ min(0, (1−γ)g(k)) − ε_num`` with its second-order term bounded by
        the speed limit and the curvature bound (``Network.curvature``), then an exact
        scale-back (see Notes).
    backend : {"osqp", "clarabel", "cvxpy"}
        ``"osqp"``: one sparse problem per network, set up once and updated every step,
        warm-started (:class:`~qpformation.qp.central.OSQPTeam`). ``"clarabel"`` and
        ``"cvxpy"`` (``"cvxpy:SOLVER"``) set up the step's compact problem each step;
        they also take ``speed="disc"``.
    gamma : float
        ``γ ∈ (0, 1]`` [dimensionless] (``safety="sampled"``).
    recovery_rate : float
        ``κ`` [1/s] (``safety="paper"``).
    speed : {"polygon", "disc"}
        The speed limit in the QP: a regular ``sides``-gon inscribed in the disc of
        radius ``v``, with a vertex on ``ū_i`` (a QP), or the disc (a cone program).
    sides : int
        ``N ≥ 4`` of the polygon.
    slack_weight : float
        ``w`` [dimensionless] of the positivity rows' penalty when relaxed.
    fault_tolerant : bool
        ``safety="sampled"`` only: add each constraint's two one-robot rows (the
        condition with the other robot stopped), so the step is safe whatever factor
        in ``[0, 1]`` a stop, slowdown or failure applies to any robot (see Notes).
    on_infeasible : {"relax", "raise", "stop"}
        The per-robot filter's policy, applied to the one team problem: after the
        positivity rows are relaxed, ``"relax"`` raises every negative ``b_c`` to 0,
        ``"raise"`` raises :class:`~qpformation.InfeasibleQP` naming the rows,
        ``"stop"`` commands zero to every robot in the problem.
    name : str, optional
        Label (default ``"qp-central"``).
    **solver_options
        Passed to the backend untouched.

    Notes
    -----
    **Guarantee** (``safety="sampled"``, :class:`~qpformation.SingleIntegrator`
    robots, jointly convex ``g`` with ``∇²g ⪯ L I`` in each robot's position). If every
    constraint has ``g ≤ 0`` at step ``k`` and **every robot moves as commanded**, then
    every constraint has ``g ≤ 0`` (indeed ``g ≤ (1−γ)g(k)``) at step ``k+1``. The rows
    and the polygon give it for the QP's optimum; the scale-back gives it for any
    command (a relaxed step): each group of robots linked by rows is scaled by the
    largest common ``s ∈ [0, 1]`` at which every one of its exact bounds holds, and
    ``s = 0`` satisfies them while ``g ≤ −ε_num/γ``. A common factor keeps a joint
    bound (``g`` is convex along the joint move). A fault that scales one robot of a
    row and not the other does not: a joint plan may have the source close in on its
    target so that the target can leave; if the source stops, the target still
    leaves. Unlike the per-robot sampled filter, the guarantee does not survive
    stops, slowdowns or failures (``docs/measurements.md``, *The centralised baseline*,
    measures what they do).
    With ``fault_tolerant=True`` it does: each constraint's condition also holds with
    either robot stopped, and ``g`` along the two robots' scaled moves is convex in
    their two factors, so it holds for any pair of factors in ``[0, 1]``.

    ``ControlOutput.info`` holds per-robot arrays (n,): ``status`` (the team step's
    :class:`~qpformation.qp.QPStatus` for robots in the problem, ``SKIPPED``
    elsewhere), ``relaxed``, ``stopped``, ``rows`` (rows of the team problem, on
    every robot in it), ``solve_time`` [s] (the team solve, on every robot in it),
    ``deviation`` (``‖sat(u_i) − sat(u_nom,i)‖²`` [m²/s²], saturated by norm to ``v``:
    the price of safety of robot ``i``, :func:`~qpformation.laws.motion_deviation`)
    and with ``"sampled"`` ``scale``.

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=1.0)
    >>> result = qf.simulate(scenario, qf.CentralisedQP(gain=1.0, backend="osqp"))
    >>> bool(result.constraint_values.max() <= 0.0)
    True
    """

    def __init__(self, gain: float = 1.0, safety: str = "paper", backend: str = "osqp",
                 gamma: float = 0.5, recovery_rate: float = 1.0, speed: str = "polygon",
                 sides: int = 16, slack_weight: float = 1e4, on_infeasible: str = "relax",
                 fault_tolerant: bool = False, name: str | None = None,
                 **solver_options: Any):
        self.gain = v.real(gain, "CentralisedQP.gain", positive=True)
        if safety not in SAFETY:
            raise InvalidInputError(f"CentralisedQP.safety must be 'paper' or 'sampled', "
                                    f"got {safety!r}")
        gm = v.real(gamma, "CentralisedQP.gamma", positive=True)
        if gm > 1:
            raise InvalidInputError(f"CentralisedQP.gamma (γ) must be in (0, 1], got {gm}")
        self.gamma = gm
        self.recovery_rate = v.real(recovery_rate, "CentralisedQP.recovery_rate",
                                    nonnegative=True)
        self.slack_weight = v.real(slack_weight, "CentralisedQP.slack_weight", positive=True)
        if not isinstance(backend, str):
            raise InvalidTypeError(f"CentralisedQP.backend must be a name, got {backend!r}")
        try:
            backend_kind(backend, team=True)
        except InvalidInputError as exc:
            raise InvalidInputError(f"CentralisedQP.backend: {exc}") from None
        if speed not in SPEED_LIMITS:
            raise InvalidInputError(f"CentralisedQP.speed must be 'polygon' or 'disc', "
                                    f"got {speed!r}")
        if isinstance(sides, bool) or not isinstance(sides, (int, np.integer)) or sides < 4:
            raise InvalidInputError(f"CentralisedQP.sides must be an integer >= 4, "
                                    f"got {sides!r}")
        check_policy(on_infeasible, "CentralisedQP")
        if name is not None and (not isinstance(name, str) or not name):
            raise InvalidInputError(f"CentralisedQP.name must be a non-empty string, "
                                    f"got {name!r}")
        if not isinstance(fault_tolerant, bool):
            raise InvalidTypeError(f"CentralisedQP.fault_tolerant must be a bool, "
                                   f"got {fault_tolerant!r}")
        if fault_tolerant and safety != "sampled":
            raise InvalidInputError("CentralisedQP.fault_tolerant applies to "
                                    "safety='sampled' only")
        filter_only = sorted(set(solver_options) & _FILTER_ONLY)
        if filter_only:
            raise InvalidInputError(
                f"CentralisedQP: {filter_only[0]} applies to QPSafetyFilter only (the per-robot "
                f"filter); CentralisedQP takes gain, safety, backend, gamma, recovery_rate, "
                "speed, sides, slack_weight, on_infeasible, fault_tolerant, name and solver "
                "settings")
        self.fault_tolerant = fault_tolerant
        self.safety = safety
        self.backend = backend
        self.speed = speed
        self.sides = int(sides)
        self.on_infeasible = on_infeasible
        self.solver_options = dict(solver_options)
        self.name = name or "qp-central"
        self._net: Network | None = None
        self._dt: float | None = None
        self._solver: TeamSolver | None = None
        # a union of teams (a batch): each team's rows, edges, names and own solver
        self._teams: list[tuple[NDArray[np.intp], NDArray[np.intp], TeamGraph,
                                TeamSolver]] = []
        # fail early on a missing package or a backend that cannot take the problem
        self._probe = make_team_solver(backend, _PROBE, self.sides, speed,
                                       **self.solver_options)
        self.last_problem: CentralProblem | None = None

    def params(self) -> dict[str, Any]:
        """The parameters, JSON-able (stored in a run's metadata)."""
        return {"gain": self.gain, "safety": self.safety, "backend": self.backend,
                "gamma": self.gamma, "recovery_rate": self.recovery_rate, "speed": self.speed,
                "sides": self.sides, "slack_weight": self.slack_weight,
                "on_infeasible": self.on_infeasible, "fault_tolerant": self.fault_tolerant,
                "solver_options": {k: val for k, val in self.solver_options.items()
                                   if isinstance(val, (int, float, str, bool))}}

    def __repr__(self) -> str:
        return f"CentralisedQP({', '.join(f'{k}={val!r}' for k, val in self.params().items())})"

    def _solvers(self) -> list[TeamSolver]:
        if self._teams:
            return [t[3] for t in self._teams]
        return [self._solver] if self._solver is not None else []

    @property
    def setups(self) -> int:
        """How many times the persistent problem was set up (``osqp``; 0 otherwise).

        One per team: a union of teams (a batch) has one problem per team. This and
        the other counters are summed over the teams of a batch; a run alone gives its
        own.
        """
        return sum(int(getattr(s, "setups", 0)) for s in self._solvers())

    @property
    def unpolished(self) -> int:
        """OSQP solves kept unpolished, their rows within ``ROW_TOLERANCE`` (``osqp``)."""
        return sum(int(getattr(s, "unpolished", 0)) for s in self._solvers())

    @property
    def stalls(self) -> int:
        """OSQP solves without a verdict or off their rows, taken as infeasible (``osqp``)."""
        return sum(int(getattr(s, "stalls", 0)) for s in self._solvers())

    def reset(self, network: Network, dt: float) -> None:
        """Prepare for a run: one team problem for a new network, one per team of a union.

        A union of independent teams (:meth:`Network.union`, a batch of scenarios)
        gets one problem and one solver per team (:meth:`Network.teams`): each team's
        step is then its lone run's, bit for bit (the same problem, the same warm
        start, its own relaxation ladder), and no team waits on another's solve.

        Raises
        ------
        QPFormationError
            ``safety="sampled"`` on robots other than
            :class:`~qpformation.SingleIntegrator` or with a constraint that has no
            curvature bound; the message names it.
        """
        self._dt = v.real(dt, "CentralisedQP: dt", positive=True)
        if network is self._net:
            return
        refuse_collisions(self, network)
        if self.safety == "sampled":
            check_sampled_scope(network, "CentralisedQP", holonomic=True)
        self._net = network
        teams = network.teams()
        if len(teams) == 1:
            self._teams = []
            self._solver = make_team_solver(self.backend, network, self.sides, self.speed,
                                            **self.solver_options)
            return
        self._solver = None
        self._teams = []
        for rows, edges in teams:
            graph = TeamGraph.of(network, rows, edges)
            self._teams.append((rows, edges, graph, make_team_solver(
                self.backend, graph, self.sides, self.speed, **self.solver_options)))

    def problem(self, network: Network, views: Views) -> CentralProblem:
        """The team QP of one step on the team's true positions (``views.own``)."""
        return self._build(network, views)[1]

    def _build(self, network: Network, views: Views) -> tuple[Any, CentralProblem]:
        """The team's terms and its QP of one step, on the true positions."""
        if self._net is not network:
            self.reset(network, self._dt if self._dt is not None else 1.0)
        terms = team_terms(network, _own(network, views), self.gain)
        return terms, build_central(
            network, terms, self.safety, float(self._dt),  # type: ignore[arg-type]
            gamma=self.gamma, recovery_rate=self.recovery_rate, sides=self.sides,
            speed=self.speed, slack_weight=self.slack_weight,
            fault_tolerant=self.fault_tolerant, positions=views.own)

    def compute(self, network: Network, views: Views, nominal: Any = None) -> ControlOutput:
        """The team's commands from one QP over every robot (true positions); no nominal."""
        refuse_nominal(self, nominal)
        net = network
        terms, pr = self._build(net, views)
        self.last_problem = pr
        n = net.n
        x = np.empty((n, 2))
        code = np.empty(n, dtype=np.int8)
        rows = np.empty(n, dtype=np.intp)
        took = np.empty(n)
        scale = np.ones(n) if self.safety == "sampled" else None
        parts = [(slice(None), pr, self._solver, net)] if not self._teams else [
            (r, pr.part(r, e), solver, graph) for r, e, graph, solver in self._teams]
        for at, part, solver, names in parts:
            sol = solve_central(part, solver, self.on_infeasible, names)  # type: ignore[arg-type]
            xp = sol.u
            if scale is not None:
                factor = central_scale(part, xp)
                xp = xp * factor[:, None]
                scale[at] = factor
            x[at] = xp
            code[at] = int(sol.status)
            rows[at] = part.rows
            took[at] = sol.solve_time
        inq = pr.in_qp
        u = terms.u_nom.copy()                 # robots in no row: eq. 3, as the law
        u[inq] = x[inq]
        status = np.where(inq, code, int(QPStatus.SKIPPED)).astype(np.int8)
        alpha = np.full(n, np.nan)
        info = step_info(status, np.where(inq, rows, 0), np.where(inq, took, 0.0),
                         motion_deviation(u, terms.u_nom, pr.vmax), scale)
        return ControlOutput(u, terms.modes, alpha, terms.g, terms.active, info)


def central_optimum(result: Any, scenario: Any, safety: str = "sampled", every: int = 20,
                    **options: Any) -> tuple[NDArray[np.intp], FloatArray]:
    """The team QP's optimal price of safety on a run's own states, every ``every`` samples.

    Parameters
    ----------
    result : SimResult
        A run of any controller on ``scenario``.
    scenario : Scenario
        The run's scenario.
    safety : {"paper", "sampled"}
        The condition of the centralised QP to evaluate.
    every : int
        Subsample: samples ``0, every, 2·every, …`` (the last sample excluded).
    **options
        Further :class:`CentralisedQP` parameters (``gain`` defaults to the run's).

    Returns
    -------
    samples : ndarray of int (K,)
        The sample indices.
    price : ndarray (K,)
        ``Σᵢ‖sat(u_i) − sat(u_nom,i)‖²`` [m²/s²] of the central optimum at those states.
    """
    every = int(v.real(every, "central_optimum: every", positive=True))
    params = result.meta.get("controller", {}).get("params", {})
    options.setdefault("gain", float(params.get("gain", 1.0)))
    ctrl = CentralisedQP(safety=safety, **options)
    net = scenario.network
    ctrl.reset(net, scenario.dt)
    samples = np.arange(0, max(len(result.t) - 1, 1), every, dtype=np.intp)
    out = np.empty(len(samples))
    for j, k in enumerate(samples):
        step = ctrl.compute(net, perfect_views(net, result.positions[k], float(result.t[k])))
        out[j] = float(step.info["deviation"].sum())
    return samples, out


class _OwnViews:
    """Only the team's true positions: what the central computer reads."""

    def __init__(self, own: FloatArray, t: float):
        self.own = own
        self.t = t
        self.leader = own
        self.source = own
        self.leader_velocity = None


def _own(network: Network, views: Views) -> Any:
    own = np.asarray(views.own, dtype=float)
    out = _OwnViews(own, views.t)
    out.leader = own[network.leader]
    out.source = own[network.source]
    return out


def _probe_network() -> Network:

    fg = FormationGraph(lead="a", goal=(0.0, 1.0), edges=[("a", "b", (0.0, -1.0))])
    cg = ConstraintGraph([RangeConstraint("b", "a", radius=2.0, critical_radius=1.5)])
    return Network.compile(("a", "b"), fg, cg, 1.0)


_PROBE = _probe_network()
