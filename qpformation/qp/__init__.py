"""The per-robot QP safety filter's problems, backends and results (DESIGN §4).

- :func:`build` / :func:`build_batch`: the inspectable QP of one robot / of the team;
- :func:`solve`: solve one problem with a named backend (:func:`available_backends`);
- :class:`QPResult`: solution, duals, status, relaxation, timings and residuals.

Backends: ``exact`` (closed form, vectorised: :func:`exact.solve_batch`), ``osqp``,
``cvxpy``, ``qpsolvers``.
"""

from .backends import Backend, available_backends, make_backend, solve, solve_with
from .problem import (
    ROW_BOX,
    ROW_CONSTRAINT,
    ROW_POSITIVITY,
    FilterOptions,
    QPBatch,
    QPProblem,
    build,
    build_batch,
    relax,
)
from .solution import QPResult

__all__ = [
    "ROW_BOX",
    "ROW_CONSTRAINT",
    "ROW_POSITIVITY",
    "Backend",
    "FilterOptions",
    "QPBatch",
    "QPProblem",
    "QPResult",
    "available_backends",
    "build",
    "build_batch",
    "make_backend",
    "relax",
    "solve",
    "solve_with",
]
