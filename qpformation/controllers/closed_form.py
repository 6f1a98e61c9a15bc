"""The paper's closed-form switched potential-field law (§V, eqs. 3–6)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from ..errors import InvalidInputError, InvalidTypeError
from ..laws import nearest_active, sum_per_robot, team_terms
from ..model.modes import Mode
from ..model.network import Network
from ..model.views import Views
from .base import ControlOutput, refuse_collisions, refuse_nominal

__all__ = ["ClosedFormSwitching"]

FloatArray = NDArray[np.float64]




@v.checked_arguments
@dataclass
class ClosedFormSwitching:
    """The switched law of paper §V, vectorised over the team.

    Each robot, from the constraints that target it, is

    - SAFE: :math:`u = -k\\nabla\\phi` (eq. 3), plus the leader's estimated velocity
      when ``feedforward`` is on (§III);
    - UNSAFE (some ``g >= 0``): :math:`u = -k\\sum_{c\\,\\text{active}}\\nabla g_c` (eq. 4);
    - CRITICAL (some ``g >= δ``, none ``>= 0``):
      :math:`u = -k(\\alpha\\nabla g^* + \\nabla\\phi)` (eq. 5), ``g*`` the active
      constraint with the largest ``g`` (``critical="sum"``: the sum of the active
      gradients), with

      .. math:: \\alpha = \\min\\Big(\\alpha_{max},\\;
                \\beta \\frac{\\|\\nabla\\phi\\|^2}{|\\nabla\\phi\\cdot\\nabla g^*|}\\Big)
                \\text{ if } \\nabla\\phi\\cdot\\nabla g^* < 0, \\text{ else } \\alpha_{max}

      (eq. 6 taken with margin ``β``), so that :math:`\\nabla\\phi\\cdot u \\le 0`.

    ``∇g`` is the gradient with respect to the robot computing its command.

    **With feedforward** the command of a follower is the law above plus ``f``, its
    estimate of its leader's velocity (§III), in SAFE and CRITICAL (not in UNSAFE,
    eq. 4). In CRITICAL, eq. 6 is taken on the whole command: with
    :math:`F = \\nabla\\phi\\cdot f`,

    .. math:: \\alpha = \\min\\Big(\\alpha_{max},\\;
              \\beta \\frac{\\|\\nabla\\phi\\|^2 - \\max(0, F)/k}
              {|\\nabla\\phi\\cdot\\nabla g^*|}\\Big)
              \\text{ if } \\nabla\\phi\\cdot\\nabla g^* < 0

    (eq. 6 with the feedforward term), and ``α_max`` otherwise, which keeps both
    :math:`\\nabla\\phi\\cdot u \\le -(1-\\beta)(k\\|\\nabla\\phi\\|^2 - \\max(0, F)) < 0`
    (the robot's own motion does not raise ``φ``) and
    :math:`\\nabla\\phi\\cdot(u - f) \\le -k(1-\\beta)\\|\\nabla\\phi\\|^2` (``φ̇`` when
    ``f`` is the leader's true velocity). It is eq. 6 itself where ``F <= 0`` (the
    feedforward does not push up ``φ``). Where ``F >= k‖∇φ‖²`` (the feedforward
    outweighs eq. 3's descent) the bound is <= 0: no ``α`` in ``(0, α_max]`` makes
    ``∇φ·u`` negative with the feedforward when ``∇φ·∇g* < 0`` (and the rate above
    is void whatever the sign); there the robot drops its
    feedforward for that step and uses eqs. 5–6 as without it;
    ``info["feedforward_dropped"]`` (n,) says where. In SAFE the feedforward law
    of §III is kept as the paper writes it, ``u = −k∇φ + f``, which has no ``α``:
    there :math:`\\nabla\\phi\\cdot u = -k\\|\\nabla\\phi\\|^2 + F` can be positive,
    and what holds is :math:`\\nabla\\phi\\cdot(u - f) = -k\\|\\nabla\\phi\\|^2`.

    Parameters
    ----------
    gain : float
        ``k`` [1/s].
    alpha_max : float
        Upper bound of ``α`` in ``(0, 1]`` [dimensionless].
    beta : float
        Margin ``β ∈ (0, 1)`` on the bound of eq. 6.
    critical : {"nearest", "sum"}
        Which active gradient eq. 5 uses.
    alpha : {"bound", "minimal"}
        ``"bound"``: the eq. 6 bound above. ``"minimal"``: the smallest ``α`` that
        makes ``ġ* ≤ 0`` with the neighbour held still,
        :math:`\\alpha^* = \\max(0, \\nabla g^*\\cdot u_{nom}) / (k\\|\\nabla g^*\\|^2)`,
        which is the QP filter's optimum with one active row (``docs/design.md``, *The QP
        filter with the paper's condition*); it obeys
        eq. 6 but may be 0 or exceed ``alpha_max``. With ``feedforward`` its
        ``u_nom`` includes the feedforward and it is not corrected as above: it may
        then have ``∇φ·u > 0``.
    feedforward : bool
        Add the leader's estimated velocity to the followers' SAFE and CRITICAL laws
        (with eq. 6 taken on the whole command, above).

    Examples
    --------
    >>> import qpformation as qf
    >>> scenario = qf.scenarios.paper_line(duration=2.0)
    >>> result = qf.simulate(scenario, qf.ClosedFormSwitching(gain=1.0))
    >>> result.positions.shape           # samples, robots, (x, y) [m]
    (41, 3, 2)
    """

    gain: float = 1.0
    alpha_max: float = 1.0
    beta: float = 0.9
    critical: str = "nearest"
    alpha: str = "bound"
    feedforward: bool = False
    name: str = "closed-form"

    def __post_init__(self) -> None:
        v.real(self.gain, "ClosedFormSwitching.gain", positive=True)
        a = v.real(self.alpha_max, "ClosedFormSwitching.alpha_max", positive=True)
        if a > 1:
            raise InvalidInputError(f"ClosedFormSwitching.alpha_max must be in (0, 1], got {a}")
        b = v.real(self.beta, "ClosedFormSwitching.beta", positive=True)
        if b >= 1:
            raise InvalidInputError(f"ClosedFormSwitching.beta must be in (0, 1), got {b}")
        if self.critical not in ("nearest", "sum"):
            raise InvalidInputError(
                f"ClosedFormSwitching.critical must be 'nearest' or 'sum', got {self.critical!r}")
        if self.alpha not in ("bound", "minimal"):
            raise InvalidInputError(
                f"ClosedFormSwitching.alpha must be 'bound' or 'minimal', got {self.alpha!r}")
        if not isinstance(self.feedforward, bool):
            raise InvalidTypeError(
                f"ClosedFormSwitching.feedforward must be a bool, got {self.feedforward!r}")
        if not isinstance(self.name, str) or not self.name:
            raise InvalidTypeError(
                f"ClosedFormSwitching.name must be a non-empty string, got {self.name!r}")

    def reset(self, network: Network, dt: float) -> None:
        """Nothing to prepare: the law is memoryless (a scenario's ``Collisions`` refused)."""
        refuse_collisions(self, network)

    def compute(self, network: Network, views: Views, nominal: Any = None) -> ControlOutput:
        """Eqs. 3–6 for every robot at once (the law computes its own commands: no nominal)."""
        refuse_nominal(self, nominal)
        net, k = network, self.gain
        n = net.n
        terms = team_terms(net, views, k, self.feedforward)                    # eq. 3
        grad_phi, u_nom, g, grad_g = terms.grad_phi, terms.u_nom, terms.g, terms.grad_target
        modes, active = terms.modes, terms.active
        ga = np.where(active[:, None], grad_g, 0.0)
        sum_g = sum_per_robot(ga, net.target, n)
        if self.critical == "sum" or net.m == 0:
            gstar = sum_g
        else:
            best = nearest_active(g, active, net.target, n)
            gstar = np.where((best >= 0)[:, None], grad_g.take(np.maximum(best, 0), axis=0), 0.0)
        dot = np.einsum("ij,ij->i", grad_phi, gstar)
        if self.alpha == "minimal":
            gg = np.einsum("ij,ij->i", gstar, gstar)
            push = np.einsum("ij,ij->i", gstar, u_nom)
            alpha = np.maximum(push, 0.0) / (k * np.where(gg > 0, gg, 1.0))
        else:
            pp = np.einsum("ij,ij->i", grad_phi, grad_phi)
            neg = dot < 0
            bound = self.beta * pp / np.where(neg, -dot, 1.0)                  # eq. 6
            alpha = np.where(neg, np.minimum(self.alpha_max, bound), self.alpha_max)
        critical = modes == Mode.CRITICAL
        unsafe = modes == Mode.UNSAFE
        info: dict[str, NDArray[np.bool_]] = {}
        if self.feedforward and self.alpha == "bound":
            u_nom, alpha, dropped = self._feedforward_bound(
                grad_phi, u_nom, gstar, dot, pp, alpha, critical)
            info["feedforward_dropped"] = dropped
        u = u_nom.copy()
        u[critical] -= k * alpha[critical, None] * gstar[critical]           # eq. 5
        u[unsafe] = -k * sum_g[unsafe]                                        # eq. 4
        alpha = np.where(critical, alpha, np.nan)
        return ControlOutput(u, modes, alpha, g, active, info)

    def _feedforward_bound(self, grad_phi: FloatArray, u_nom: FloatArray, gstar: FloatArray,
                           dot: FloatArray, pp: FloatArray, alpha: FloatArray,
                           critical: NDArray[np.bool_]
                           ) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """Eq. 6 with the feedforward term, for CRITICAL robots (see the class notes).

        Returns the nominal command (the feedforward removed where it is dropped),
        ``α`` and where the feedforward was dropped (n,).
        """
        k = self.gain
        ff = u_nom + k * grad_phi                     # the feedforward term f (0: the lead)
        push = np.maximum(np.einsum("ij,ij->i", grad_phi, ff), 0.0)     # max(0, ∇φ·f)
        neg = dot < 0
        room = pp - push / k                          # ‖∇φ‖² − max(0, ∇φ·f)/k
        bound = self.beta * room / np.where(neg, -dot, 1.0)              # eq. 6 with f
        a_ff = np.where(neg, np.minimum(self.alpha_max, bound), self.alpha_max)
        # no room (∇φ·f >= k‖∇φ‖²): no α gives ∇φ·u <= −(1−β)k·room < 0 with f
        dropped = critical & ~(room > 0)
        keep = critical & (room > 0)
        alpha = np.where(keep, a_ff, alpha)
        u_nom = np.where(dropped[:, None], -k * grad_phi, u_nom)                # eq. 3
        return u_nom, alpha, dropped
