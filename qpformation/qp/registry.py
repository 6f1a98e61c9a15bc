"""Every QP backend by name, per robot and per team: one plain dict, :data:`BACKENDS`.

A backend name is ``KIND`` or ``KIND:SOLVER`` (``"cvxpy:OSQP"``,
``"qpsolvers:daqp"``). Each kind has its wrapper module (``exact``, ``osqp_``,
``cvxpy_``, ``qpsolvers_``; the team solvers in :mod:`.team_solvers`), imported the
first time a backend of that kind is made, so ``import qpformation`` loads no solver
package; one whose package is missing raises
:class:`~qpformation.errors.BackendNotAvailable`.

================  ===========================  ==============================  =======
kind              per robot (``QPSafetyFilter``)  per team (``CentralisedQP``)   solver
================  ===========================  ==============================  =======
``exact``         the vectorised closed form   —                               no
``osqp``          OSQP, one solver per robot   OSQP, set up once per team      no
``cvxpy``         one DPP problem per row count  the compact problem, each step  yes
``qpsolvers``     any installed QP solver      —                               yes
``clarabel``      —                            the compact problem (cones)     no
================  ===========================  ==============================  =======
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ..errors import BackendNotAvailable, InvalidInputError
from .exact import ExactBackend
from .team import SPEED_LIMITS
from .team_solvers import ClarabelTeam, CvxpyTeam, OSQPTeam

__all__ = ["BACKENDS", "BackendKind", "backend_kind", "make_backend", "make_team_solver",
           "robot_factory", "team_factory"]


@dataclass(frozen=True)
class BackendKind:
    """One kind of backend: how to make its per-robot backend and its team solver.

    Attributes
    ----------
    robot : callable or None
        ``robot(solver, **options) -> Backend`` (None: no per-robot backend).
    team : callable or None
        ``team(network, sides, solver, **options) -> TeamSolver`` (None: no team solver).
    takes_solver : bool
        Whether ``KIND:SOLVER`` names a solver of it.
    cones : bool
        Whether its team solver takes ``speed="disc"`` (second-order cones).
    package : str
        The package it needs (named when it is missing).
    """

    robot: Callable[..., Any] | None
    team: Callable[..., Any] | None
    takes_solver: bool
    cones: bool
    package: str


def _exact(solver: str | None, **options: Any) -> Any:
    return ExactBackend(**options)


def _osqp(solver: str | None, **options: Any) -> Any:
    from .osqp_ import OSQPBackend
    return OSQPBackend(**options)


def _cvxpy(solver: str | None, **options: Any) -> Any:
    from .cvxpy_ import CvxpyBackend
    return CvxpyBackend(solver, **options)


def _qpsolvers(solver: str | None, **options: Any) -> Any:
    from .qpsolvers_ import QPSolversBackend
    return QPSolversBackend(solver, **options)


def _osqp_team(network: Any, sides: int, solver: str | None, **options: Any) -> Any:
    return OSQPTeam(network, sides, **options)


def _clarabel_team(network: Any, sides: int, solver: str | None, **options: Any) -> Any:
    return ClarabelTeam(**options)


def _cvxpy_team(network: Any, sides: int, solver: str | None, **options: Any) -> Any:
    return CvxpyTeam(solver, **options)


#: Every backend kind by name (see the module's table).
BACKENDS: dict[str, BackendKind] = {
    "exact": BackendKind(_exact, None, False, False, "numpy"),
    "osqp": BackendKind(_osqp, _osqp_team, False, False, "osqp"),
    "cvxpy": BackendKind(_cvxpy, _cvxpy_team, True, True, "cvxpy"),
    "qpsolvers": BackendKind(_qpsolvers, None, True, False, "qpsolvers"),
    "clarabel": BackendKind(None, _clarabel_team, False, True, "clarabel"),
}


def backend_kind(name: Any, team: bool = False) -> tuple[str, BackendKind, str | None]:
    """``(kind, entry, solver)`` of a backend name, or an error listing the known ones.

    ``team`` asks for a kind with a team solver (else one with a per-robot backend).
    """
    if not isinstance(name, str):
        raise InvalidInputError(f"backend must be a name, got {name!r}")
    kind, _, solver = name.partition(":")
    known = sorted(k for k, e in BACKENDS.items() if (e.team if team else e.robot) is not None)
    if kind not in known:
        what = "team QP backend" if team else "QP backend"
        raise InvalidInputError(f"unknown {what} {name!r}; known: {known}")
    entry = BACKENDS[kind]
    if solver and not entry.takes_solver:
        raise InvalidInputError(f"{'team ' if team else ''}QP backend {kind!r} takes no "
                                f"solver, got {solver!r}")
    return kind, entry, solver or None


def _made(kind: str, entry: BackendKind, make: Callable[[], Any]) -> Any:
    try:
        return make()
    except ImportError as exc:
        raise BackendNotAvailable(f"QP backend {kind!r} is not available: {exc}; install "
                                  f"it with `pip install {entry.package}`") from exc


def robot_factory(name: str, solver: str | None = None) -> Callable[..., Any]:
    """``make(**options) -> Backend`` of the per-robot backend ``name``."""
    kind, entry, suffix = backend_kind(name)
    solver = solver if solver is not None else suffix
    if solver is not None and not entry.takes_solver:
        raise InvalidInputError(f"QP backend {kind!r} takes no solver, got {solver!r}")
    assert entry.robot is not None
    robot = entry.robot
    return lambda **options: _made(kind, entry, lambda: robot(solver, **options))


def team_factory(name: str, speed: str = "polygon") -> Callable[..., Any]:
    """``make(network, sides, **options) -> TeamSolver`` of the team backend ``name``."""
    kind, entry, solver = backend_kind(name, team=True)
    if speed == "disc" and not entry.cones:
        cones = sorted(k for k, e in BACKENDS.items() if e.team is not None and e.cones)
        raise InvalidInputError(
            f"backend {kind!r} solves QPs only; speed='disc' is a second-order cone "
            f"program: use backend={cones[0]!r} or {cones[1]!r}, or speed='polygon'")
    assert entry.team is not None
    team = entry.team
    return lambda network, sides, **options: _made(
        kind, entry, lambda: team(network, sides, solver, **options))


def make_backend(backend: str, solver: str | None = None, **options: Any) -> Any:
    """A fresh per-robot backend (with its own persistent solvers).

    Parameters
    ----------
    backend : str
        ``"exact"``, ``"osqp"``, ``"cvxpy"``, ``"qpsolvers"``, optionally ``":SOLVER"``.
    solver : str, optional
        The solver of ``cvxpy`` / ``qpsolvers`` (overrides a ``":SOLVER"`` suffix).
    **options
        Backend / solver options, passed through.

    Raises
    ------
    BackendNotAvailable
        The backend's package (or the solver) is not installed.

    Examples
    --------
    >>> import qpformation as qf
    >>> type(qf.qp.make_backend("exact")).__name__
    'ExactBackend'
    """
    return robot_factory(backend, solver)(**options)


def make_team_solver(backend: str, network: Any, sides: int, speed: str, **options: Any
                     ) -> Any:
    """A team solver for ``network`` (or one team of it, :class:`~.team.TeamGraph`).

    ``backend`` names a kind with a team solver (``"osqp"``, ``"clarabel"``,
    ``"cvxpy"``, ``"cvxpy:SOLVER"``).

    Raises
    ------
    InvalidInputError
        An unknown backend, or ``speed="disc"`` (a second-order cone program) with a
        QP-only backend (``osqp``).
    BackendNotAvailable
        The backend's package is not installed (the message gives the install command).

    Examples
    --------
    >>> import qpformation as qf
    >>> net = qf.scenarios.paper_line().network
    >>> solver = qf.qp.make_team_solver("osqp", net, sides=8, speed="polygon")
    >>> type(solver).__name__
    'OSQPTeam'
    """
    if speed not in SPEED_LIMITS:
        raise InvalidInputError(f"speed must be 'polygon' or 'disc', got {speed!r}")
    return team_factory(backend, speed)(network, sides, **options)
