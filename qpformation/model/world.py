"""Sphere worlds and their navigation functions (paper §III, ref. [9]).

The paper gives the lead robot "a navigation function [9]" and then uses the
quadratic one of free space. This module gives the lead the navigation function
of Rimon and Koditschek for a *sphere world*: a disk of bounds with disjoint disk
obstacles inside it. With ``γ = ‖q − q_goal‖²`` and the obstacle functions

.. math::
    \\beta_0 = r_0^2 - \\|q - c_0\\|^2 \\;\\text{(bounds)}, \\qquad
    \\beta_i = \\|q - c_i\\|^2 - r_i^2 \\;\\text{(obstacle } i\\text{)}, \\qquad
    \\beta = \\prod_{i=0}^{M} \\beta_i,

the navigation function and its gradient are

.. math::
    \\varphi = \\frac{\\gamma}{(\\gamma^\\kappa + \\beta)^{1/\\kappa}}, \\qquad
    \\nabla\\varphi = (\\gamma^\\kappa + \\beta)^{-1/\\kappa - 1}
    \\Big(\\beta\\,\\nabla\\gamma - \\frac{\\gamma}{\\kappa}\\nabla\\beta\\Big),

with ``∇γ = 2(q − q_goal)`` and ``∇β = Σ_i ∇β_i Π_{j≠i} β_j``. The formula is evaluated
in the world's normalised coordinates ``q̃ = (q − c_0)/r_0`` (bounds: the unit disk), so
that ``γ ≤ 4`` and ``φ`` does not flatten to 1 in large worlds; the gradient is taken
with respect to ``q`` (``∇_q φ = ∇_q̃ φ / r_0``). ``φ`` is 0 at the goal,
1 on the boundary of free space, and for ``κ`` large enough its only critical points
in free space are the goal (a minimum) and saddles. :meth:`NavigationFunction.check`
samples the free space for other minima; :func:`smallest_kappa` finds the smallest
adequate ``κ`` on a grid.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import InvalidInputError, InvalidTypeError, NavigationFunctionError

__all__ = ["DEFAULT_KAPPA", "NavigationFunction", "SphereWorld", "gradients_of_many",
           "smallest_kappa"]

FloatArray = NDArray[np.float64]

#: The ``κ`` used when none is given; :func:`smallest_kappa` on the shipped worlds
#: is below it (``tests/model/test_world.py`` checks it).
DEFAULT_KAPPA = 6.0


def _disk(value: Any, what: str) -> tuple[tuple[float, float], float]:
    """``((x, y), r)`` from a ``(center, radius)`` pair, else an error naming ``what``."""
    if isinstance(value, (str, bytes)) or not isinstance(value, (Sequence, np.ndarray)) \
            or len(value) != 2:
        raise InvalidTypeError(f"{what} must be a pair (center, radius), got {value!r}")
    c = v.point(value[0], f"{what} center")
    r = v.real(value[1], f"{what} radius", positive=True, length=True)
    return c, r


@v.checked_arguments
@dataclass(frozen=True)
class SphereWorld:
    """A disk of bounds with disjoint disk obstacles inside it.

    Parameters
    ----------
    bounds : (center, radius)
        The world's disk: center ``(x, y)`` [m], radius [m].
    obstacles : sequence of (center, radius)
        Disk obstacles [m]; each lies strictly inside the bounds and they are disjoint
        (closed disks that do not touch).
    name : str
        A label for error messages and figures.

    Raises
    ------
    InvalidInputError
        An obstacle outside (or touching) the bounds, or overlapping (touching)
        another; the message names the world and the obstacles.

    Examples
    --------
    >>> import qpformation as qf
    >>> world = qf.SphereWorld(bounds=((0.0, 3.0), 8.0),
    ...                        obstacles=[((-1.3, 3.0), 0.8), ((1.3, 3.0), 0.8)], name="gap")
    >>> [radius for center, radius in world.obstacles]
    [0.8, 0.8]
    """

    bounds: tuple[tuple[float, float], float]
    obstacles: Sequence[tuple[tuple[float, float], float]] = ()
    name: str = "world"
    centers: FloatArray = field(init=False, repr=False, compare=False)
    radii: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise InvalidTypeError(f"SphereWorld.name must be a str, got {self.name!r}")
        b = _disk(self.bounds, f"world {self.name!r}: bounds")
        if isinstance(self.obstacles, (str, bytes)) or not isinstance(
                self.obstacles, (Sequence, np.ndarray)):
            raise InvalidTypeError(f"world {self.name!r}: obstacles must be a list of "
                                   f"(center, radius) pairs, got {self.obstacles!r}")
        obs = tuple(_disk(o, f"world {self.name!r}: obstacle {k}")
                    for k, o in enumerate(self.obstacles))
        (bx, by), br = b
        for k, ((x, y), r) in enumerate(obs):
            if np.hypot(x - bx, y - by) + r >= br:
                raise InvalidInputError(
                    f"world {self.name!r}: obstacle {k} (center ({x}, {y}), radius {r}) is "
                    f"not strictly inside the bounds (center ({bx}, {by}), radius {br})")
        for a in range(len(obs)):
            for k in range(a + 1, len(obs)):
                (xa, ya), ra = obs[a]
                (xk, yk), rk = obs[k]
                if np.hypot(xa - xk, ya - yk) <= ra + rk:
                    raise InvalidInputError(
                        f"world {self.name!r}: obstacles {a} and {k} overlap or touch "
                        f"(centers {np.hypot(xa - xk, ya - yk):.4g} m apart, radii {ra} + "
                        f"{rk}); a sphere world needs disjoint obstacles")
        object.__setattr__(self, "bounds", b)
        object.__setattr__(self, "obstacles", obs)
        object.__setattr__(self, "centers", np.array(
            [b[0]] + [c for c, _ in obs], dtype=float).reshape(-1, 2))
        object.__setattr__(self, "radii", np.array([br] + [r for _, r in obs], dtype=float))

    def beta_terms(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Each obstacle function ``β_i`` (k, M+1) [m²] and its gradient (k, M+1, 2) [m].

        Column 0 is the bounds (``β_0 = r_0² − ‖q − c_0‖²``), column ``i`` obstacle
        ``i − 1`` (``β_i = ‖q − c_i‖² − r_i²``); ``q`` is (k, 2) [m].
        """
        d = q[:, None, :] - self.centers[None, :, :]
        sign = np.ones(len(self.radii))
        sign[0] = -1.0
        b = sign * (np.einsum("kij,kij->ki", d, d) - self.radii**2)
        return b, 2.0 * sign[None, :, None] * d

    def clearance(self, q: FloatArray) -> FloatArray:
        """Signed distance [m] (k,) from each point of ``q`` (k, 2) to free space's boundary.

        Negative inside an obstacle or outside the bounds.
        """
        q = np.asarray(q, dtype=float).reshape(-1, 2)
        dist = np.linalg.norm(q[:, None, :] - self.centers[None], axis=-1)
        s = dist - self.radii
        s[:, 0] = -s[:, 0]
        return np.asarray(s.min(axis=1))

    def is_free(self, q: FloatArray) -> NDArray[np.bool_]:
        """Whether each point of ``q`` (k, 2) [m] is in the open free space."""
        return np.asarray(self.clearance(q) > 0.0)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able description."""
        (c, r) = self.bounds
        return {"name": self.name, "bounds": [list(c), r],
                "obstacles": [[list(oc), orad] for oc, orad in self.obstacles]}


def _as_points(q: Any) -> tuple[FloatArray, bool]:
    arr = np.asarray(q, dtype=float)
    if arr.shape == (2,):
        return arr.reshape(1, 2), True
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise InvalidInputError(f"NavigationFunction: points must have shape (n, 2), "
                                f"got {arr.shape}")
    return arr, False


@v.checked_arguments
@dataclass(frozen=True)
class NavigationFunction:
    """The Rimon–Koditschek navigation function of a sphere world to a goal.

    Parameters
    ----------
    world : SphereWorld
    goal : (x, y)
        Destination [m], in the world's free space.
    kappa : float, default :data:`DEFAULT_KAPPA`
        ``κ > 0`` [dimensionless]; large enough, ``φ`` has no local minimum but the
        goal (:meth:`check`).

    Raises
    ------
    InvalidInputError
        ``κ <= 0``, or a goal outside the free space (inside an obstacle or outside
        the bounds); the message names the world.

    Notes
    -----
    Outside free space (``β < 0``) ``β`` is clipped to 0, so ``φ = 1`` there and
    ``−∇φ`` still points out of the obstacle (along ``∇β``).

    Examples
    --------
    >>> import qpformation as qf
    >>> world = qf.SphereWorld(bounds=((0.0, 0.0), 5.0), obstacles=[((2.0, 0.0), 0.5)])
    >>> nav = qf.NavigationFunction(world, goal=(4.0, 0.0), kappa=6.0)
    >>> float(nav.value((4.0, 0.0)))           # 0 at the goal
    0.0
    """

    world: SphereWorld
    goal: tuple[float, float]
    kappa: float = DEFAULT_KAPPA
    _coef: FloatArray = field(init=False, repr=False, compare=False)
    _grad: FloatArray = field(init=False, repr=False, compare=False)
    _origin: FloatArray = field(init=False, repr=False, compare=False)
    _goal: FloatArray = field(init=False, repr=False, compare=False)
    _inv_r02: float = field(init=False, repr=False, compare=False)
    _origin_col: FloatArray = field(init=False, repr=False, compare=False)   # c_0 (2, 1)
    _goal_col: FloatArray = field(init=False, repr=False, compare=False)     # q_goal (2, 1)
    _minima: dict[int, FloatArray] = field(default_factory=dict, init=False, repr=False,
                                            compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.world, SphereWorld):
            raise InvalidTypeError(f"NavigationFunction.world must be a SphereWorld, "
                                   f"got {type(self.world).__name__}")
        goal = v.point(self.goal, "NavigationFunction.goal")
        k = v.real(self.kappa, f"world {self.world.name!r}: kappa", positive=True)
        if not self.world.is_free(np.array([goal]))[0]:
            raise InvalidInputError(
                f"world {self.world.name!r}: goal {goal} is not in the free space "
                "(inside an obstacle or outside the bounds)")
        object.__setattr__(self, "goal", goal)
        object.__setattr__(self, "kappa", k)
        # Normalised coordinates q̃ = (q − c_0)/r_0: the bounds are the unit disk. Each
        # obstacle function is affine in (q̃_x, q̃_y, ‖q̃‖², 1):
        #   β_0 = 1 − ‖q̃‖²,   β_i = ‖q̃‖² − 2 c̃_i·q̃ + ‖c̃_i‖² − r̃_i²,
        # so that all of them are one matrix product; rows are obstacles (bounds first).
        # Centred coordinates p = q − c_0 [m]; the obstacle functions of the normalised
        # coordinates q̃ = p/r_0 (bounds: the unit disk) are affine in (p_x, p_y, ‖p‖², 1):
        #   β_0 = (r_0² − ‖p‖²)/r_0²,   β_i = (‖p‖² − 2c_i'·p + ‖c_i'‖² − r_i²)/r_0²,
        # c_i' = c_i − c_0, so all of them are one matrix product (rows: bounds first).
        (c0, r0) = self.world.bounds
        c = self.world.centers[1:] - np.asarray(c0)
        rr = self.world.radii[1:]
        coef = np.zeros((len(rr) + 1, 4))
        coef[0] = (0.0, 0.0, -1.0, r0 * r0)
        coef[1:, 0:2] = -2.0 * c
        coef[1:, 2] = 1.0
        coef[1:, 3] = np.einsum("ij,ij->i", c, c) - rr * rr
        # ∇_p β_i = 2σ_i(p − c_i')/r_0² (σ_0 = −1, c_0' = 0; σ_i = 1), so
        # Σ_i ∇β_i/β_i = (2/r_0²)(p·Σ_i σ_i/β_i − Σ_i σ_i c_i'/β_i): rows [σ_i, σ_i c_i'].
        grad = np.zeros((len(rr) + 1, 3))
        grad[0, 0] = -1.0
        grad[1:, 0] = 1.0
        grad[1:, 1:] = c
        object.__setattr__(self, "_coef", coef / (r0 * r0))
        object.__setattr__(self, "_grad", np.ascontiguousarray(grad.T))
        object.__setattr__(self, "_origin", np.asarray(c0, dtype=float))
        object.__setattr__(self, "_goal", np.asarray(goal, dtype=float))
        object.__setattr__(self, "_inv_r02", 1.0 / (r0 * r0))
        object.__setattr__(self, "_origin_col", np.asarray(c0, dtype=float).reshape(2, 1))
        object.__setattr__(self, "_goal_col", np.asarray(goal, dtype=float).reshape(2, 1))
        object.__setattr__(self, "_minima", {})

    def _betas(self, q: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``aug = (p_x, p_y, ‖p‖², 1)`` (4, n), ``e = q − q_goal`` (2, n) [m], ``γ`` (n,).

        ``p = q − c_0`` [m]; ``γ = ‖e‖²/r_0²`` is that of the normalised coordinates
        [dimensionless], and ``self._coef @ aug`` is every ``β_i`` (M+1, n). The rows
        are planes of (2, n) arrays, one operation per quantity (NumPy's per-call cost,
        not arithmetic, dominates at a thousand points).
        """
        aug = np.empty((4, len(q)))
        p = aug[0:2]
        np.subtract(q.T, self._origin_col, out=p)
        np.multiply(p[0], p[0], out=aug[2])
        aug[2] += p[1] * p[1]
        aug[3] = 1.0
        e = q.T - self._goal_col                             # q − q_goal, rounded at |q|
        gamma = e[0] * e[0]
        gamma += e[1] * e[1]
        gamma *= self._inv_r02
        return aug, e, gamma

    def _grad_beta(self, aug: FloatArray, b: FloatArray, beta: FloatArray) -> FloatArray:
        """``r_0²/2 · ∇_q β`` (2, n) [m], ``∇β = Σ_i ∇β_i Π_{j≠i} β_j`` (ref. [9]).

        As ``β·Σ_i ∇β_i/β_i`` (one reciprocal and one matrix product; ``b``, every
        ``β_i``, is overwritten by its reciprocal); where some ``β_i`` is exactly 0
        that form is 0·∞, and those points take the products of the others without
        division (prefix and suffix products).
        """
        with np.errstate(divide="ignore", invalid="ignore"):
            w = self._grad @ np.reciprocal(b, out=b)         # (3, n): Σσ_i/β_i, Σσ_i c_i'/β_i
            gb = aug[0:2] * w[0]
            gb -= w[1:]
            gb *= beta
        if not np.isfinite(w[0].sum()):                  # some 1/β_i is not finite
            cols = np.flatnonzero(~np.isfinite(w[0]))
            bb = self._coef @ aug[:, cols]
            ones = np.ones((1, len(cols)))
            pre = np.cumprod(np.vstack([ones, bb[:-1]]), axis=0)
            suf = np.cumprod(np.vstack([ones, bb[:0:-1]]), axis=0)[::-1]
            others = pre * suf                               # Π_{j≠i} β_j
            sigma = self._grad[0][:, None]
            cen = self._grad[1:]                             # (2, M+1): c_i' (0: bounds)
            dp = aug[0:2, cols][:, None, :] - cen[:, :, None]    # (2, M+1, k)
            gb[:, cols] = np.einsum("ik,jik->jk", sigma * others, dp)
        return gb

    @cached_property
    def scale(self) -> float:
        """``s`` [m²] with ``s·φ ≈ ½‖q − q_goal‖²`` near the goal (equal Hessians there).

        Near the goal ``φ ≈ ‖q − q_goal‖² / (r_0² β̃(q_goal)^{1/κ})`` (``β̃``: normalised
        coordinates), so ``s = ½ r_0² β̃(q_goal)^{1/κ}``. A positive multiple of a
        navigation function is one; the lead uses ``s·φ`` so that its law near the goal
        is the quadratic one's.
        """
        aug, _, _ = self._betas(np.array([self.goal], dtype=float))
        beta = float(np.prod(self._coef @ aug))
        return float(0.5 * self.world.bounds[1] ** 2 * beta ** (1.0 / self.kappa))

    def value(self, q: FloatArray) -> FloatArray:
        """``φ`` [dimensionless] at the points ``q`` (n, 2) [m], shape (n,) (ref. [9])."""
        pts, one = _as_points(q)
        aug, _, gamma = self._betas(pts)
        beta = np.maximum(np.prod(self._coef @ aug, axis=0), 0.0)   # β⁺: φ = 1 outside
        k = self.kappa
        out = gamma * (gamma**k + beta) ** (-1.0 / k)        # φ = γ/(γ^κ + β)^{1/κ}
        return out[0] if one else out

    def gradient(self, q: FloatArray) -> FloatArray:
        """``∇φ`` [1/m] at the points ``q`` (n, 2) [m], shape (n, 2) (§III, ref. [9]).

        ``∇φ = (γ^κ + β)^{−1/κ−1} (β∇γ − (γ/κ)∇β)``, with ``∇_q γ = 2(q − q_goal)/r_0²``
        and ``∇_q β`` of :meth:`_grad_beta`. Every obstacle function of every point is
        one matrix product, ``∇β`` one more; no loop over obstacles.
        """
        pts, one = _as_points(q)
        aug, e, gamma = self._betas(pts)
        b = self._coef @ aug                                 # every β_i (M+1, n)
        beta = np.multiply.reduce(b, axis=0)
        gb = self._grad_beta(aug, b, beta)
        beta_p = np.maximum(beta, 0.0)                       # β⁺ (−∇φ still points out)
        k = self.kappa
        s = gamma**k
        s += beta_p
        f = s ** (-1.0 - 1.0 / k)                            # (γ^κ + β)^{−1/κ−1}
        f *= 2.0 * self._inv_r02
        c = f * gamma
        c *= 1.0 / k
        gb *= c
        f *= beta_p
        e *= f
        e -= gb                                              # (2, n), rows x and y
        out = e.T
        return out[0] if one else out

    def spurious_minima(self, resolution: int = 201) -> FloatArray:
        """Local minima of ``φ`` (k, 2) [m] found on a grid of free space, but the goal.

        The bounds' square is sampled at ``resolution × resolution`` points; a free
        point whose 8 neighbours are free and all have a larger ``φ`` is a local
        minimum of the sampled function. The goal's cell (within one grid step) is
        left out; saddles are not minima and are not reported.
        """
        (cx, cy), r = self.world.bounds
        n = int(resolution)
        if n < 5:
            raise InvalidInputError(f"spurious_minima: resolution must be >= 5, got {n}")
        if n in self._minima:                                # the object is immutable
            return self._minima[n].copy()
        xs = np.linspace(cx - r, cx + r, n)
        ys = np.linspace(cy - r, cy + r, n)
        X, Y = np.meshgrid(xs, ys, indexing="ij")
        pts = np.column_stack([X.ravel(), Y.ravel()])
        free = self.world.is_free(pts).reshape(n, n)
        phi = np.where(free.ravel(), self.value(pts), np.inf).reshape(n, n)
        c = phi[1:-1, 1:-1]
        is_min = free[1:-1, 1:-1].copy()
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                if dx == 0 and dy == 0:
                    continue
                nb = phi[1 + dx:n - 1 + dx, 1 + dy:n - 1 + dy]
                is_min &= np.isfinite(nb) & (nb > c)
        ii, jj = np.nonzero(is_min)
        found = np.column_stack([xs[ii + 1], ys[jj + 1]])
        step = 2.0 * r / (n - 1)
        far = np.linalg.norm(found - np.asarray(self.goal), axis=1) > 1.5 * step
        self._minima[n] = np.asarray(found[far])
        return self._minima[n].copy()

    def check(self, resolution: int = 201) -> None:
        """Raise if :meth:`spurious_minima` finds a local minimum other than the goal.

        Raises
        ------
        NavigationFunctionError
            ``κ`` is too small for this world and goal; the message names the world,
            ``κ``, the first minimum found, and :func:`smallest_kappa`.
        """
        found = self.spurious_minima(resolution)
        if len(found):
            x, y = found[0]
            raise NavigationFunctionError(
                f"world {self.world.name!r}: kappa = {self.kappa:g} is too small for a "
                f"navigation function to goal {self.goal}: phi has a local minimum at "
                f"({x:.3f}, {y:.3f}) (and {len(found) - 1} more); raise kappa "
                "(qf.smallest_kappa finds the smallest adequate one)")


@dataclass(frozen=True)
class _Stack:
    """The coefficients of ``L`` navigation functions as planes (·, M, L), padded to ``M``.

    A padding row is ``β ≡ 1`` (coefficients ``(0, 0, 0, 1)``, gradient row 0): it
    changes neither ``β`` nor ``∇β``, exactly (a product with 1, a sum with 0, both taken
    row by row in a fixed order), so a world's gradient does not depend on the others
    stacked with it.
    """

    coef: FloatArray        # (4, M, L): β_i = c0 p_x + c1 p_y + c2 ‖p‖² + c3
    grad: FloatArray        # (3, M, L): σ_i, σ_i c_i'
    origin: FloatArray      # (2, L)
    goal: FloatArray        # (2, L)
    inv_r02: FloatArray     # (L,)
    kappa: FloatArray       # (L,)

    @classmethod
    def of(cls, navs: Sequence[NavigationFunction]) -> _Stack:
        m = max(len(nf._coef) for nf in navs)
        coef = np.zeros((4, m, len(navs)))
        coef[3] = 1.0
        grad = np.zeros((3, m, len(navs)))
        for k, nf in enumerate(navs):
            coef[:, :len(nf._coef), k] = nf._coef.T
            grad[:, :len(nf._coef), k] = nf._grad
        return cls(coef, grad, np.array([nf._origin for nf in navs]).T.copy(),
                   np.array([nf._goal for nf in navs]).T.copy(),
                   np.array([nf._inv_r02 for nf in navs]),
                   np.array([nf.kappa for nf in navs]))


_STACKS: dict[int, tuple[Sequence[NavigationFunction], _Stack]] = {}


def gradients_of_many(navs: Sequence[NavigationFunction], q: FloatArray) -> FloatArray:
    """``∇φ_l(q_l)`` [1/m] (L, 2): navigation function ``l`` at the point ``q[l]`` [m].

    :meth:`NavigationFunction.gradient`'s formula (ref. [9]) for ``L`` different worlds,
    one point each (the leads of a batch of scenarios, each in its own world), in one
    pass with no loop over worlds or obstacles: every ``β_i`` of every world from its
    coefficient planes, ``β`` their product, ``∇β = β·Σ_i ∇β_i/β_i``. Products and sums
    over the obstacles run row by row in a fixed order, so the result for world ``l`` is
    the same, bit for bit, whatever worlds are stacked with it (a lone run's lead takes
    this path too, with ``L = 1``); it agrees with :meth:`NavigationFunction.gradient`
    to rounding. The stacked coefficients are kept for the last few sequences ``navs``
    (by identity: a network's own tuple). A point where some ``β_i`` is exactly 0 takes
    its own :meth:`NavigationFunction.gradient`.
    """
    key = id(navs)
    hit = _STACKS.get(key)
    if hit is None or hit[0] is not navs:
        if len(_STACKS) >= 8:
            _STACKS.pop(next(iter(_STACKS)))
        hit = (navs, _Stack.of(navs))
        _STACKS[key] = hit
    st = hit[1]
    q = np.asarray(q, dtype=float)
    px = q[:, 0] - st.origin[0]
    py = q[:, 1] - st.origin[1]
    pp = px * px + py * py
    c = st.coef
    b = c[0] * px
    b += c[1] * py
    b += c[2] * pp
    b += c[3]                                                    # (M, L): every β_i
    beta = np.multiply.reduce(b, axis=0)                         # row by row
    g = st.grad
    with np.errstate(divide="ignore", invalid="ignore"):
        r = 1.0 / b
        w0 = np.add.reduce(g[0] * r, axis=0)                     # Σσ_i/β_i
        wx = np.add.reduce(g[1] * r, axis=0)                     # Σσ_i c_i'/β_i
        wy = np.add.reduce(g[2] * r, axis=0)
        gbx = (px * w0 - wx) * beta                              # r_0²/2 · ∇β
        gby = (py * w0 - wy) * beta
    ex = q[:, 0] - st.goal[0]
    ey = q[:, 1] - st.goal[1]
    gamma = (ex * ex + ey * ey) * st.inv_r02
    beta_p = np.maximum(beta, 0.0)
    s = gamma**st.kappa + beta_p
    f = s ** (-1.0 / st.kappa) * (2.0 * st.inv_r02) / s          # 2(γ^κ + β)^{−1/κ−1}/r_0²
    a = f * beta_p
    cc = f * gamma * (1.0 / st.kappa)
    out = np.empty((len(q), 2))
    out[:, 0] = a * ex - cc * gbx
    out[:, 1] = a * ey - cc * gby
    for k in np.flatnonzero(~np.isfinite(w0)):                   # some β_i exactly 0
        out[k] = navs[int(k)].gradient(q[k])
    return out


def smallest_kappa(world: SphereWorld, goal: tuple[float, float],
                   kappas: Sequence[float] | None = None, resolution: int = 201) -> float:
    """The smallest ``κ`` of a grid for which ``φ`` has no spurious minimum.

    Parameters
    ----------
    world : SphereWorld
    goal : (x, y)
        Destination [m].
    kappas : sequence of float, optional
        Candidates, tried in increasing order (default 1, 1.5, 2, ..., 20).
    resolution : int
        Grid of :meth:`NavigationFunction.spurious_minima`.

    Raises
    ------
    NavigationFunctionError
        No candidate is adequate; the message names the world and the largest tried.

    Examples
    --------
    >>> import qpformation as qf
    >>> from qpformation.model import smallest_kappa
    >>> world = qf.SphereWorld(bounds=((0.0, 0.0), 5.0), obstacles=[((2.0, 0.0), 0.5)])
    >>> smallest_kappa(world, goal=(4.0, 0.0), kappas=[2.0, 4.0, 6.0], resolution=40)
    2.0
    """
    grid = sorted(float(k) for k in (np.arange(1.0, 20.01, 0.5) if kappas is None else kappas))
    if not grid:
        raise InvalidInputError("smallest_kappa: no candidate kappa given")
    for k in grid:
        if not len(NavigationFunction(world, goal, k).spurious_minima(resolution)):
            return k
    raise NavigationFunctionError(
        f"world {world.name!r}: no kappa up to {grid[-1]:g} gives a navigation function "
        f"to goal {tuple(goal)}; try larger candidates")
