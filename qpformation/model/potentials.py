"""Potential functions of the lead robot and of the followers (paper §III).

Lead robot, quadratic navigation function:

.. math:: \\phi = \\tfrac12 \\|q - q_{goal}\\|^2, \\qquad \\nabla\\phi = q - q_{goal}.

In a sphere world (``Scenario(world=...)``) the lead's potential is instead the
world's navigation function to its goal, scaled to match the quadratic one at the goal
(:attr:`~qpformation.NavigationFunction.scale` ``· φ``, ref. [9]); every law takes its
``∇φ`` from :func:`gradients`.

Follower ``i`` of leader ``j``, with ``q̄ = q_j − q_i`` and ``q̄^d = −offset``:

.. math:: \\phi_i = \\tfrac12 \\|\\bar q^d - \\bar q\\|^2, \\qquad
          \\nabla\\phi_i = \\partial\\phi_i/\\partial q_i = \\bar q^d - \\bar q
          = q_i - (q_j + \\text{offset}).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .world import gradients_of_many

__all__ = ["follower_gradient", "follower_potential", "gradients", "lead_gradient",
           "lead_potential", "potentials"]

FloatArray = NDArray[np.float64]


def lead_potential(q: FloatArray, goal: FloatArray) -> FloatArray:
    """``φ = ½‖q − q_goal‖²`` [m²]; ``q`` (..., 2) [m], ``goal`` (2,) [m]."""
    d = np.asarray(q) - np.asarray(goal)
    return np.asarray(0.5 * np.sum(d * d, axis=-1))


def lead_gradient(q: FloatArray, goal: FloatArray) -> FloatArray:
    """``∇φ = q − q_goal`` [m]."""
    return np.asarray(q, dtype=float) - np.asarray(goal, dtype=float)


def follower_potential(q: FloatArray, q_leader: FloatArray, offset: FloatArray) -> FloatArray:
    """``φ_i = ½‖q̄^d − q̄‖²`` [m²] with ``q̄ = q_leader − q``, ``q̄^d = −offset`` (§III)."""
    e = follower_gradient(q, q_leader, offset)
    return np.asarray(0.5 * np.sum(e * e, axis=-1))


def follower_gradient(q: FloatArray, q_leader: FloatArray, offset: FloatArray) -> FloatArray:
    """``∇φ_i = q̄^d − q̄ = q − (q_leader + offset)`` [m] (§III)."""
    return np.asarray(q, dtype=float) - (np.asarray(q_leader, dtype=float)
                                         + np.asarray(offset, dtype=float))


def gradients(own: FloatArray, leader_seen: FloatArray, offset: FloatArray,
              goal: FloatArray, is_lead: NDArray[np.bool_],
              navigation: Sequence[Any] = ()) -> FloatArray:
    """Every robot's ``∇φ`` [m] at once.

    Parameters
    ----------
    own : ndarray (..., n, 2)
        Each robot's own position [m] (any leading axes: a run's samples, say).
    leader_seen : ndarray (..., n, 2)
        Each follower's view of its leader [m] (the lead's row is ignored).
    offset : ndarray (n, 2)
        Each follower's set-point offset [m] (the lead's row is ignored).
    goal : ndarray (2,)
        The lead's goal [m].
    is_lead : ndarray of bool (n,)
    navigation : sequence of NavigationFunction or None, optional
        One per lead (in row order): where given, that lead's ``∇φ`` is
        ``s·∇φ_nav`` of the world's navigation function (``s``: its ``scale``) [m];
        the leads of a batch, each in its own world, in one pass
        (:func:`~qpformation.world.gradients_of_many`).
    """
    grad = own - leader_seen - offset                                   # §III
    if own.ndim == 2:
        grad[is_lead] = own[is_lead] - goal
    else:
        grad[..., is_lead, :] = own[..., is_lead, :] - goal
    if any(nf is not None for nf in navigation):
        leads = np.flatnonzero(is_lead)
        worlds = _worlds(navigation)
        rows = leads[worlds.index]
        if own.ndim == 2:
            grad[rows] = worlds.scale[:, None] * gradients_of_many(worlds.navs, own[rows])
        else:                                     # every sample's lead in one pass
            lead = own[..., rows, :]
            many = worlds.navs * (lead.size // (2 * len(rows)))
            grad[..., rows, :] = worlds.scale[:, None] * gradients_of_many(
                many, lead.reshape(-1, 2)).reshape(lead.shape)
    return grad


class _Worlds:
    """The leads of a batch that have a navigation function: their index, ``s``, and them."""

    def __init__(self, navigation: Sequence[Any]):
        self.index = np.array([k for k, nf in enumerate(navigation) if nf is not None],
                              dtype=np.intp)
        self.navs = tuple(navigation[k] for k in self.index)
        self.scale = np.array([nf.scale for nf in self.navs])


_WORLDS: dict[int, tuple[Sequence[Any], _Worlds]] = {}


def _worlds(navigation: Sequence[Any]) -> _Worlds:
    """:class:`_Worlds` of ``navigation``, kept for the last few (by identity)."""
    hit = _WORLDS.get(id(navigation))
    if hit is None or hit[0] is not navigation:
        if len(_WORLDS) >= 8:
            _WORLDS.pop(next(iter(_WORLDS)))
        hit = (navigation, _Worlds(navigation))
        _WORLDS[id(navigation)] = hit
    return hit[1]


def potentials(own: FloatArray, leader_seen: FloatArray, offset: FloatArray,
               goal: FloatArray, is_lead: NDArray[np.bool_],
               navigation: Sequence[Any] = ()) -> FloatArray:
    """Every robot's ``φ`` [m²] at once (same arguments as :func:`gradients`)."""
    e = gradients(own, leader_seen, offset, goal, is_lead)
    phi = np.asarray(0.5 * np.einsum("ij,ij->i", e, e))
    for row, nf in zip(np.flatnonzero(is_lead), navigation):
        if nf is not None:
            phi[row] = nf.scale * nf.value(own[row])
    return phi
