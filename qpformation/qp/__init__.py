"""The per-robot QP safety filter's problems, backends and results (DESIGN §4).

- :func:`build` / :func:`build_batch`: the inspectable QP of one robot / of the team;
- :func:`solve_batch`: the one solve path (every backend, the one relaxation ladder);
  :func:`solve` is that path on one problem with a named backend
  (:func:`available_backends`);
- :class:`QPResult`: solution, duals, status, relaxation, timings and residuals;
- :class:`QPStatus` and :class:`RowKind`: how a solve ended, what a row is.

Backends: ``exact`` (closed form, vectorised: :func:`exact.solve_many`), ``osqp``,
``cvxpy``, ``qpsolvers``.
"""

from .backends import (
    Backend,
    BatchSolution,
    available_backends,
    make_backend,
    solve,
    solve_batch,
    solve_with,
)
from .options import SAFETY, FilterOptions
from .problem import QPBatch, QPProblem, relax
from .rows import assemble, build, build_batch
from .sampled import rounding_margin, sampled_bound, sampled_scale
from .solution import QPResult
from .status import QPStatus, RowKind

__all__ = [
    "SAFETY",
    "Backend",
    "BatchSolution",
    "FilterOptions",
    "QPBatch",
    "QPProblem",
    "QPResult",
    "QPStatus",
    "RowKind",
    "assemble",
    "available_backends",
    "build",
    "build_batch",
    "make_backend",
    "relax",
    "rounding_margin",
    "sampled_bound",
    "sampled_scale",
    "solve",
    "solve_batch",
    "solve_with",
]
