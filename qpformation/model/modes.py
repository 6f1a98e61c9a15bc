"""The three modes of every robot and their classification (paper §V)."""

from __future__ import annotations

from enum import IntEnum

import numpy as np
from numpy.typing import NDArray

__all__ = ["Mode", "classify"]


class Mode(IntEnum):
    """A robot's mode: SAFE (eq. 3), CRITICAL (eq. 5) or UNSAFE (eq. 4).

    Examples
    --------
    >>> import qpformation as qf
    >>> [mode.name for mode in qf.Mode]
    ['SAFE', 'CRITICAL', 'UNSAFE']
    >>> qf.Mode(2)
    <Mode.UNSAFE: 2>
    """

    SAFE = 0
    CRITICAL = 1
    UNSAFE = 2


def classify(g: NDArray[np.float64], delta: NDArray[np.float64], target: NDArray[np.intp],
             n: int) -> tuple[NDArray[np.int8], NDArray[np.bool_]]:
    """Classify robots from the constraints that target them.

    A robot is UNSAFE if any constraint on it has ``g >= 0``, CRITICAL if none is
    violated but one is active (``g >= δ``), SAFE otherwise.

    Parameters
    ----------
    g, delta : ndarray (m,)
        Constraint values and thresholds.
    target : ndarray of int (m,)
        Row of the target robot of each constraint edge.
    n : int
        Number of robots.

    Returns
    -------
    modes : ndarray of int8 (n,)
        :class:`Mode` values.
    active : ndarray of bool (m,)
        ``g >= δ``.
    """
    active = g >= delta
    level = active.astype(np.int8) + (g >= 0)
    modes = np.zeros(n, dtype=np.int8)
    if len(g):
        np.maximum.at(modes, target, level)
    return modes, active
