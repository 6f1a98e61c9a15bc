"""The QP layer: each robot's problem and the team's, the one relaxation ladder, the backends.

- :func:`build` / :func:`build_batch`: the inspectable QP of one robot / of the team
  (:mod:`.rows`, :mod:`.problem`); :mod:`.sampled`: the sampled condition's bound, its
  rounding margin and its scale-back;
- :func:`solve_batch`: the one solve path of the per-robot problems (every backend, the
  one relaxation ladder of :mod:`.ladder`); :func:`solve` is that path on one problem
  with a named backend (:func:`available_backends`);
- :mod:`.team` and :mod:`.team_solvers`: the centralised team QP and its solvers, on the
  same ladder;
- :data:`BACKENDS` (:mod:`.registry`): every backend by name, per robot and per team;
- :class:`QPResult`: solution, duals, status, relaxation, timings and residuals;
- :class:`QPStatus` and :class:`RowKind`: how a solve ended, what a row is.
"""

from .backends import (
    Backend,
    BatchSolution,
    available_backends,
    solve,
    solve_batch,
    solve_with,
)
from .ladder import POLICIES
from .options import SAFETY, FilterOptions
from .problem import QPBatch, QPProblem, relax
from .registry import BACKENDS, make_backend, make_team_solver
from .rows import assemble, build, build_batch
from .sampled import rounding_margin, sampled_bound, sampled_scale
from .solution import QPResult
from .status import QPStatus, RowKind

__all__ = [
    "BACKENDS",
    "POLICIES",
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
    "make_team_solver",
    "relax",
    "rounding_margin",
    "sampled_bound",
    "sampled_scale",
    "solve",
    "solve_batch",
    "solve_with",
]
