"""The OSQP backend: OSQP's own API, one solver object per robot, updated and warm-started.

Each robot (``key``) gets one ``osqp.OSQP`` object set up once with a dense pattern
(``P`` upper triangle of 2×2, ``A`` of ``capacity × 2``); every step only its values
are updated (``Px``, ``q``, ``Ax``, ``u``), unused rows get ``u = +∞``, and the
previous solution warm-starts the next. A robot that needs more rows than its object
holds gets a larger one.

OSQP's default tolerance (``eps_abs = eps_rel = 1e-3``, no polishing) measured up to 0.13
away from the exact optimum on 3,000 random instances shaped like the filter's (3e-2 on
the filter's own problems), so this backend uses, unless overridden,
``eps_abs = eps_rel = 1e-9``, ``polishing = True`` with ``polish_refine_iter = 10``
(3 refinements left KKT residuals of 1e-6 on relaxed problems with duals ~3e3),
``max_iter = 100000``, ``scaling = 0``
(these 2-variable rows are already well scaled) and ``verbose = False``. Any other
OSQP setting passes through untouched. ADMM at this tolerance stalls on rare
instances (measured: 3 in 5,000 random ones with OSQP's default Ruiz scaling, 2 others
without it, and a warm start from an unrelated problem makes it likelier): a solve
that ends without a verdict is repeated once on a fresh solver with the other scaling
(``scaling = 10`` ↔ ``0``). If that too ends without a verdict, the problem is decided
by its exact solution (:func:`~qpformation.qp.exact.solve_single`: the problem has two
variables) and counted in :attr:`OSQPBackend.stalls`. The sampled filter's rows stall
ADMM where two constraints pull a robot in nearly opposite directions (rows with
cosine −0.99999997 and duals of 5.7e5 on the ``forest`` experiment); those are
decided exactly too, and the run goes on.

OSQP 1.1 prints "Polishing not needed" from C whenever polishing finds no active row,
whatever ``verbose`` says; with ``quiet=True`` (default) the backend sends the
process's standard output to ``/dev/null`` during each solve (a few µs).
"""

from __future__ import annotations

import difflib
import io
from contextlib import nullcontext, redirect_stderr, redirect_stdout
from typing import Any

import numpy as np
import osqp
import scipy.sparse as sp
from numpy.typing import NDArray

from .._io import Caught, silenced
from .._signals import interrupts_held
from ..errors import InvalidInputError, SolverError
from . import exact
from .status import QPStatus

__all__ = ["DEFAULTS", "OSQPBackend"]

FloatArray = NDArray[np.float64]

#: The settings this backend uses unless the caller gives others.
DEFAULTS: dict[str, Any] = {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True,
                            "max_iter": 100000, "scaling": 0, "polish_refine_iter": 10,
                            "verbose": False, "warm_starting": True}
_SOLVED = {osqp.SolverStatus.OSQP_SOLVED}
_INFEASIBLE = {osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE,
               osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE}
_BIG = np.inf


def _pattern(capacity: int) -> tuple[sp.csc_matrix, sp.csc_matrix]:
    P = sp.csc_matrix((np.array([1.0, 0.0, 1.0]), np.array([0, 0, 1]), np.array([0, 1, 3])),
                      shape=(2, 2))
    rows = np.arange(capacity)
    A = sp.csc_matrix((np.ones(2 * capacity), np.concatenate([rows, rows]),
                       np.array([0, capacity, 2 * capacity])), shape=(capacity, 2))
    return P, A


def _check_settings(settings: dict[str, Any]) -> None:
    """Refuse unknown setting names and values OSQP rejects, naming them, at once."""
    P, A = _pattern(1)
    plain = osqp.OSQP()
    plain.setup(P, np.zeros(2), A, np.full(1, -_BIG), np.full(1, _BIG), verbose=False)
    known = {k for k in dir(plain.settings) if not k.startswith("_")}
    for key in settings:
        if key not in known:
            near = difflib.get_close_matches(key, sorted(known), n=1)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise InvalidInputError(f"OSQP has no setting {key!r}{hint}")
    s = osqp.OSQP()
    # OSQP says why through Python's sys.stdout or C's standard streams: catch all three
    told = io.StringIO()
    failure: Exception | None = None
    with silenced(capture=True, stderr=True) as caught, redirect_stdout(told), \
            redirect_stderr(told):
        try:
            s.setup(P, np.zeros(2), A, np.full(1, -_BIG), np.full(1, _BIG), **settings)
        except Exception as exc:  # OSQP says why on its C output only
            failure = exc
    said = caught.text + told.getvalue()
    if failure is not None:
        why = "; ".join(ln.split(":", 1)[-1].strip() for ln in said.splitlines()
                        if "validate_settings" in ln) or str(failure)
        raise InvalidInputError(f"OSQP rejected the settings: {why}")


class OSQPBackend:
    """OSQP with one persistent, warm-started solver per key (robot).

    Parameters
    ----------
    quiet : bool
        Silence OSQP's C-level output during solves.
    **settings
        OSQP settings; they override :data:`DEFAULTS`.
    """

    name = "osqp"

    #: Solves that ended twice without a verdict and were decided exactly (see the module).
    stalls: int

    def __init__(self, quiet: bool = True, **settings: Any):
        self.stalls = 0
        self.quiet = bool(quiet)
        self.settings = {**DEFAULTS, **settings}
        self._solvers: dict[Any, tuple[Any, int]] = {}
        _check_settings(self.settings)

    def silenced(self) -> Any:
        """A block in which OSQP's C output goes nowhere (:func:`qpformation._io.silenced`)."""
        return silenced() if self.quiet else nullcontext(Caught())

    def _solver(self, key: Any, rows: int, retry: bool = False) -> tuple[Any, int]:
        entry = self._solvers.get(key)
        if entry is not None and entry[1] >= rows:
            return entry
        settings = self.settings
        if retry:
            settings = {**settings, "scaling": 0 if settings.get("scaling", 10) else 10}
        cap = max(rows, 1)
        P, A = _pattern(cap)
        s = osqp.OSQP()
        try:
            s.setup(P, np.zeros(2), A, np.full(cap, -_BIG), np.full(cap, _BIG), **settings)
        except (ValueError, TypeError) as exc:
            raise InvalidInputError(f"OSQP rejected the settings {self.settings}: {exc}") from exc
        except Exception as exc:
            raise SolverError(f"OSQP setup failed: {exc}") from exc
        entry = (s, cap)
        self._solvers[key] = entry
        return entry

    def solve(self, P: FloatArray, q: FloatArray, A: FloatArray, b: FloatArray,
              key: Any = None) -> tuple[FloatArray | None, FloatArray | None, QPStatus]:
        """Solve ``min ½uᵀPu + qᵀu, A u ≤ b``; status ``OPTIMAL`` or ``INFEASIBLE``.

        ``key=None`` is a one-off problem: a fresh solver, not kept. A solve that
        stops without a verdict (iteration limit) is repeated once on a fresh solver
        with the other scaling, then decided by the exact 2-variable solution
        (status ``DECIDED_EXACTLY``, counted in :attr:`stalls`).
        """
        r = len(b)
        if key is None:
            self._solvers.pop(None, None)
        res = self._run(key, r, P, q, A, b)
        if res.info.status_val not in _SOLVED | _INFEASIBLE:
            self._solvers.pop(key, None)
            res = self._run(key, r, P, q, A, b, retry=True)
        if key is None:
            self._solvers.pop(None, None)
        st = res.info.status_val
        if st in _SOLVED:
            return np.array(res.x), np.maximum(np.array(res.y[:r]), 0.0), QPStatus.OPTIMAL
        if st in _INFEASIBLE:
            return None, None, QPStatus.INFEASIBLE
        self.stalls += 1                                     # twice without a verdict
        x, z, found = exact.solve_single(P, q, A, b)
        if found and x is not None:
            return np.array(x), np.maximum(np.array(z), 0.0), QPStatus.DECIDED_EXACTLY
        return None, None, QPStatus.INFEASIBLE

    def _run(self, key: Any, r: int, P: FloatArray, q: FloatArray, A: FloatArray,
             b: FloatArray, retry: bool = False) -> Any:
        s, cap = self._solver(key, r, retry)
        if r == cap:
            Ax = np.concatenate([A[:, 0], A[:, 1]])
            u = b
        else:
            Ax = np.zeros(2 * cap)
            Ax[:r] = A[:, 0]
            Ax[cap:cap + r] = A[:, 1]
            u = np.full(cap, _BIG)
            u[:r] = b
        try:
            s.update(q=q, u=u, Px=np.array([P[0, 0], P[0, 1], P[1, 1]]), Ax=Ax)
            with self.silenced(), interrupts_held():
                res = s.solve(raise_error=False)
        except Exception as exc:
            raise SolverError(f"OSQP failed on problem {key!r}: {exc}") from exc
        if res.info.status_val == osqp.SolverStatus.OSQP_SIGINT:
            raise KeyboardInterrupt      # OSQP's handler took a Ctrl-C: it is the caller's
        return res
