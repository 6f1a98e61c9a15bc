"""The two vocabularies of the QP layer: what a row is, and how a solve ended."""

from __future__ import annotations

from enum import IntEnum

__all__ = ["CONSTRAINT_ROW", "EPS_GRAD", "POSITIVITY_ROW", "QPStatus", "REALISABLE_ROW",
           "RowKind"]


class RowKind(IntEnum):
    """What a row of a robot's QP is (``PADDING``: an unused slot, ``0·u ≤ 1``).

    Examples
    --------
    >>> from qpformation.qp import RowKind
    >>> [k.name for k in RowKind]
    ['PADDING', 'CONSTRAINT', 'POSITIVITY', 'OTHER', 'REALISABLE']
    """

    PADDING = -1
    #: ``∇g_c·u ≤ b_c`` of a constraint edge (``ġ_c ≤ b_c``, or its sampled-time form).
    CONSTRAINT = 0
    #: Eq. 6's positivity bound ``â_φ·u ≤ 0``.
    POSITIVITY = 1
    #: A generic row of a user's own problem (not built by the filter).
    OTHER = 2
    #: A car's steering cone ``n·u ≤ 0``: the commands it realises through a step
    #: (the sampled filter; never relaxed).
    REALISABLE = 3


class QPStatus(IntEnum):
    """How one robot's step ended (``info["status"]``, :class:`QPResult`, the backends).

    Examples
    --------
    >>> from qpformation.qp import QPStatus
    >>> [s.name for s in QPStatus][:4]
    ['SKIPPED', 'OPTIMAL', 'RELAXED_POSITIVITY', 'RELAXED_RATES']
    >>> int(QPStatus.OPTIMAL)
    1
    """

    #: No row: the command is the nominal one and no solver was called.
    SKIPPED = 0
    #: The QP as built was solved.
    OPTIMAL = 1
    #: Infeasible as built; solved with the positivity row relaxed to a slack.
    RELAXED_POSITIVITY = 2
    #: Still infeasible; solved with the negative rates relaxed to 0 (``"relax"``).
    RELAXED_RATES = 3
    #: Infeasible; the robot was commanded zero (``"stop"``).
    STOPPED = 4
    #: Infeasible and left unsolved (``on_infeasible="none"``; a backend's verdict).
    INFEASIBLE = 5
    #: The backend stopped without a verdict and the QP as built was decided by its
    #: exact 2-variable solution (OSQP after a stall; ``OSQPBackend.stalls``).
    DECIDED_EXACTLY = 6


#: The row kinds as plain ints, for comparisons with arrays of kinds (comparing an
#: array with an IntEnum member is slow).
CONSTRAINT_ROW = int(RowKind.CONSTRAINT)
POSITIVITY_ROW = int(RowKind.POSITIVITY)
REALISABLE_ROW = int(RowKind.REALISABLE)
#: A row whose normal is shorter than this is degenerate [constraint units / m].
EPS_GRAD = 1e-12
