"""The team's terms of one control step, computed once for every law (paper §III–V).

Both the closed-form switched law and the QP safety filter start from the same
quantities, evaluated for every robot at once from its own view only: ``∇φ``
(§III), the SAFE command of eq. 3 (with the leader's estimated velocity when
feedforward is on), the constraint values and gradients as each target sees them
(§IV) and the modes (§V). :func:`team_terms` is the one place they are computed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .model.modes import classify
from .model.network import Network
from .model.potentials import gradients
from .model.robots import saturate

__all__ = ["TeamTerms", "motion_deviation", "nearest_active", "team_terms"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TeamTerms:
    """The team's vectorised terms of one step (every robot, from its own view).

    Attributes
    ----------
    grad_phi : ndarray (n, 2)
        ``∇φ`` of each robot's potential [m] (§III).
    u_nom : ndarray (n, 2)
        The SAFE law, eq. 3, ``−k∇φ`` (plus the leader's estimated velocity with
        feedforward) [m/s].
    g : ndarray (m,)
        Constraint values as the targets see them [constraint units; m² for range].
    grad_source, grad_target : ndarray (m, 2)
        ``∂g/∂q_source`` and ``∂g/∂q_target`` of each edge [constraint units / m].
    modes : ndarray of int8 (n,)
        :class:`~qpformation.Mode` of each robot.
    active : ndarray of bool (m,)
        ``g >= δ``.

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.laws import TeamTerms, team_terms
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.0]]))
    >>> terms = team_terms(net, views, gain=1.0)
    >>> isinstance(terms, TeamTerms), terms.u_nom.shape
    (True, (3, 2))
    """

    grad_phi: FloatArray
    u_nom: FloatArray
    g: FloatArray
    grad_source: FloatArray
    grad_target: FloatArray
    modes: NDArray[np.int8]
    active: NDArray[np.bool_]


def team_terms(network: Network, views: Any, gain: float, feedforward: bool = False
               ) -> TeamTerms:
    """Eq. 3, the constraints and the modes for every robot at once.

    Parameters
    ----------
    network : Network
    views : Views
        The robots' local views (``own``, ``leader``, ``source``, and
        ``leader_velocity`` for feedforward).
    gain : float
        ``k`` [1/s].
    feedforward : bool
        Add each follower's estimate of its leader's velocity to eq. 3 (§III).

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.laws import team_terms
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.0]]))
    >>> terms = team_terms(net, views, gain=1.0)
    >>> terms.g.round(2).tolist()                        # ‖q_i − q_j‖² − r² [m²]
    [-1.56, -1.56]
    """
    net = network
    own = views.own
    grad_phi = gradients(own, views.leader, net.offset, net.goal, net.is_lead,
                         net.navigation)
    g, grad_s, grad_t = net.evaluate(views.source, own.take(net.target, axis=0))
    modes, active = classify(g, net.delta, net.target, net.n)
    u_nom = -gain * grad_phi                                                # eq. 3
    if feedforward and views.leader_velocity is not None:
        u_nom = u_nom + np.where(net.is_lead[:, None], 0.0, views.leader_velocity)
    return TeamTerms(grad_phi, u_nom, g, grad_s, grad_t, modes, active)


def motion_deviation(u: FloatArray, u_nom: FloatArray, max_speed: float | FloatArray
                     ) -> FloatArray:
    """``‖sat(u_i) − sat(u_nom,i)‖²`` of every robot (n,) [m²/s²]: the price of safety.

    ``sat`` is the robot model's saturation by norm to ``max_speed`` [m/s] (one for
    all, or one per robot (n,)), so the figure compares the motion a controller
    commands with the motion eq. 3 would command; it is 0 wherever the controller
    leaves eq. 3 alone.

    Examples
    --------
    >>> import numpy as np
    >>> from qpformation.laws import motion_deviation
    >>> motion_deviation(np.array([[0.1, 0.0]]), np.array([[0.0, 0.0]]), max_speed=0.2).round(4)
    array([0.01])
    """
    k = len(u)
    if np.ndim(max_speed):
        max_speed = np.concatenate([max_speed, max_speed])
    both = saturate(np.concatenate([np.asarray(u, dtype=float),
                                    np.asarray(u_nom, dtype=float)]), max_speed)[0]
    d = both[:k] - both[k:]
    return np.asarray(np.einsum("ij,ij->i", d, d))


def nearest_active(g: FloatArray, active: NDArray[np.bool_], target: NDArray[np.intp],
                   n: int) -> NDArray[np.intp]:
    """For each robot, the active edge with the largest ``g`` (nearest boundary), or -1.

    Examples
    --------
    >>> import numpy as np
    >>> from qpformation.laws import nearest_active
    >>> g = np.array([-0.5, -0.2, -0.9])
    >>> nearest_active(g, g >= -0.6, target=np.array([0, 0, 1]), n=2).tolist()
    [1, -1]
    """
    gmax = np.full(n, -np.inf)
    ga = np.where(active, g, -np.inf)
    if len(g):
        np.maximum.at(gmax, target, ga)
    best = np.full(n, -1, dtype=np.intp)
    hit = active & (ga == gmax[target])
    rows = np.flatnonzero(hit)
    best[target[rows[::-1]]] = rows[::-1]  # the first such edge wins on ties
    return best


def sum_per_robot(values: FloatArray, target: NDArray[np.intp], n: int) -> FloatArray:
    """Sum rows (m, 2) of ``values`` into their target robots (n, 2)."""
    out = np.empty((n, 2))
    out[:, 0] = np.bincount(target, weights=values[:, 0], minlength=n)
    out[:, 1] = np.bincount(target, weights=values[:, 1], minlength=n)
    return out
