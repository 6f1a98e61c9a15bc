"""Shared QP test problems: known answers, and random instances shaped like the filter's."""

from __future__ import annotations

import numpy as np

from qpformation.qp import QPProblem, RowKind
from qpformation.qp.backends import available_backends

SQUARE = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])

# backends the agreement tests run over (default solver of each); those not installed
# are skipped with the reason
BACKENDS = ("exact", "osqp", "cvxpy", "qpsolvers")


def installed(name: str) -> bool:
    return name.partition(":")[0] in available_backends()


def make_problem(u_nom, rows=(), b=None, kinds=None, P=None, robot="R0") -> QPProblem:
    u_nom = np.asarray(u_nom, dtype=float)
    A = np.asarray(rows, dtype=float).reshape(-1, 2)
    r = len(A)
    b = np.zeros(r) if b is None else np.asarray(b, dtype=float)
    kinds = np.full(r, RowKind.CONSTRAINT, dtype=np.int8) if kinds is None else np.asarray(
        kinds, dtype=np.int8)
    edges = np.where(kinds == RowKind.CONSTRAINT, np.arange(r), -1).astype(np.intp)
    labels = tuple(f"c{i}" if k == RowKind.CONSTRAINT else ("positivity" if k == RowKind.POSITIVITY
                                                       else f"row{i}")
                   for i, k in enumerate(kinds))
    P = np.eye(2) if P is None else np.asarray(P, dtype=float)
    return QPProblem(robot, P, -u_nom, A, b, kinds, edges, labels, 1, u_nom)


def bounded(u_nom, rows, b, vmax, kinds=None, P=None) -> QPProblem:
    """The rows and four more, the square |u_x|, |u_y| ≤ vmax: QPs with more rows."""
    rows = np.asarray(rows, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float)
    kinds = (np.full(len(rows), RowKind.CONSTRAINT) if kinds is None else np.asarray(kinds))
    return make_problem(u_nom, np.vstack([rows, SQUARE]), np.concatenate([b, np.full(4, vmax)]),
                        np.concatenate([kinds, np.full(4, RowKind.OTHER)]), P)


# (name, problem, expected optimum) worked out by hand
KNOWN = [
    ("unconstrained", make_problem([0.3, -0.2]), [0.3, -0.2]),
    ("inactive row", make_problem([0.3, -0.2], [[0.0, 2.0]]), [0.3, -0.2]),
    # u_nom = (0, 1) against ġ = 2u_y ≤ 0 → (0, 0)
    ("halfplane", make_problem([0.0, 1.0], [[0.0, 2.0]]), [0.0, 0.0]),
    # u_nom = (1, 1), row x + y ≤ 0 → projection (0, 0)
    ("diagonal", make_problem([1.0, 1.0], [[1.0, 1.0]]), [0.0, 0.0]),
    # u_nom = (1, 2), rows x ≤ 0.5, y ≤ 0.25 → vertex (0.5, 0.25)
    ("vertex", make_problem([1.0, 2.0], [[1.0, 0.0], [0.0, 1.0]], [0.5, 0.25]), [0.5, 0.25]),
    # the corner of the square |u_x|, |u_y| ≤ 0.2
    ("square corner", bounded([3.0, -3.0], np.zeros((0, 2)), [], 0.2), [0.2, -0.2]),
    # rate row x ≤ −0.1 within the square 0.2 and u_nom = (1, 0.5) → (−0.1, 0.2)
    ("rate and square", bounded([1.0, 0.5], [[1.0, 0.0]], [-0.1], 0.2), [-0.1, 0.2]),
    # weighted Hessian P = diag(1, 4): min ½x² + 2y² − x − 4y  s.t. x + y ≤ 0
    # → KKT: x − 1 + λ = 0, 4y − 4 + λ = 0, x + y = 0 → x = −y, λ = 1 − x, 4y − 4 + 1 + y = 0
    # → y = 0.6, x = −0.6
    ("weighted", make_problem([1.0, 4.0], [[1.0, 1.0]], P=np.diag([1.0, 4.0])), [-0.6, 0.6]),
]


def random_problem(rng: np.random.Generator) -> QPProblem:
    """A feasible random problem with the filter's row shapes.

    0–3 constraint rows (normals of norm 0.3–3.2 [like ∂g/∂q = 2d], rates that are 0 or
    random), an optional unit positivity row, an optional bounding square, a nominal of up to
    3 m/s, and sometimes a relaxed Hessian ``I + w â âᵀ``. A point ``x_f`` inside the
    square satisfies every row, so the problem is feasible.
    """
    vmax = float(rng.uniform(0.1, 1.0))
    x_f = rng.uniform(-vmax, vmax, size=2) * rng.uniform(0.0, 1.0)
    nc = int(rng.integers(0, 4))
    ang = rng.uniform(-np.pi, np.pi, size=nc)
    A = (rng.uniform(0.3, 3.2, size=nc)[:, None]
         * np.stack([np.cos(ang), np.sin(ang)], axis=1))
    slack = np.where(rng.random(nc) < 0.3, 0.0, rng.exponential(0.3, size=nc))
    b = A @ x_f + slack
    if rng.random() < 0.3:
        b = np.where(b > 0, 0.0, b) if rng.random() < 0.5 else np.maximum(b, 0.0)
        b = np.maximum(b, A @ x_f)
    kinds = [RowKind.CONSTRAINT] * nc
    rows, rhs = list(A), list(b)
    P = np.eye(2)
    if rng.random() < 0.5:
        t = rng.uniform(-np.pi, np.pi)
        a = np.array([np.cos(t), np.sin(t)])
        if a @ x_f > 0:
            a = -a
        if rng.random() < 0.2:
            P = P + float(rng.choice([1.0, 100.0, 1e4])) * np.outer(a, a)
        else:
            rows.append(a)
            rhs.append(0.0)
            kinds.append(RowKind.POSITIVITY)
    u_nom = rng.normal(size=2) * rng.uniform(0.05, 3.0)
    A2 = np.array(rows).reshape(-1, 2)
    if rng.random() < 0.7:
        return bounded(u_nom, A2, rhs, vmax, kinds=kinds, P=P)
    return make_problem(u_nom, A2, rhs, kinds, P)
