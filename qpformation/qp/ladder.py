"""The one relaxation ladder: how an infeasible QP is relaxed, for per-robot and team problems.

A step's problems are *units*: one per robot for the per-robot filter (a
:class:`~qpformation.qp.QPBatch`), one per team for the team QP. Each problem kind
implements :class:`Rungs`, and :func:`climb` runs the same ladder on it:

1. every unit as built;
2. for the units left infeasible that have a positivity row, that row relaxed to a
   penalty of weight ``w`` (every policy but ``"none"``);
3. then, by the policy ``on_infeasible``: ``"relax"`` relaxes the negative rates to 0
   (``u = 0`` is then feasible; a unit its solver still leaves unsolved is commanded
   zero, ``STOPPED``), ``"stop"`` commands zero, ``"raise"`` raises
   :class:`~qpformation.InfeasibleQP` naming the unit and its hard rows (the one
   message, :func:`infeasible_error`), ``"none"`` leaves them unsolved (``INFEASIBLE``).

The statuses are :class:`~qpformation.qp.QPStatus` values, one per unit.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ..errors import InfeasibleQP, InvalidInputError
from .status import QPStatus

__all__ = ["POLICIES", "Rungs", "check_policy", "climb", "infeasible_error"]

IntArray = NDArray[np.intp]

#: The policies for a QP infeasible with its positivity row relaxed (see the module).
POLICIES = ("relax", "raise", "stop", "none")


def check_policy(value: Any, who: str, allowed: Sequence[str] = POLICIES[:3]) -> str:
    """``value`` if it is one of ``allowed`` (``on_infeasible``), else an error naming ``who``."""
    if not isinstance(value, str) or value not in allowed:
        shown = ", ".join(repr(p) for p in allowed[:-1]) + f" or {allowed[-1]!r}"
        raise InvalidInputError(f"{who}.on_infeasible must be {shown}, got {value!r}")
    return value


def infeasible_error(who: str, robot: str, rows: Sequence[str], b: Any) -> InfeasibleQP:
    """The one :class:`~qpformation.InfeasibleQP`: ``who`` (a robot's or a team QP) and its rows."""
    rows = tuple(rows)
    return InfeasibleQP(
        f"{who} is infeasible even with the positivity row relaxed; hard rows {list(rows)} "
        f"with b = {np.round(np.asarray(b, dtype=float), 6).tolist()} (use "
        "on_infeasible='relax' or 'stop', or a larger max_speed)", robot=robot, rows=rows)


class Rungs(Protocol):
    """What the ladder needs of a problem kind, on the units of one step."""

    def solve(self, level: str, units: IntArray) -> NDArray[np.int8]:
        """Solve ``units`` at ``level``, keep what is found, return each unit's status.

        ``level``: ``"none"`` (as built), ``"positivity"`` or ``"rates"``; a status is
        ``OPTIMAL`` or ``DECIDED_EXACTLY`` when found, ``INFEASIBLE`` when not.
        """
        ...

    def has_positivity(self, units: IntArray) -> NDArray[np.bool_]:
        """Which of ``units`` have a positivity row (only they are relaxed at rung 2)."""
        ...

    def stop(self, units: IntArray) -> None:
        """Command ``units`` zero (their robots in the problem)."""
        ...

    def error(self, unit: int) -> InfeasibleQP:
        """The error for ``unit`` under ``"raise"`` (:func:`infeasible_error`)."""
        ...


_FOUND = (int(QPStatus.OPTIMAL), int(QPStatus.DECIDED_EXACTLY))


def _found(status: NDArray[np.int8]) -> NDArray[np.bool_]:
    return (status == _FOUND[0]) | (status == _FOUND[1])


def climb(rungs: Rungs, units: int, on_infeasible: str = "relax") -> NDArray[np.int8]:
    """Run the ladder (see the module) on ``units`` units; their statuses (int8)."""
    if on_infeasible not in POLICIES:
        raise InvalidInputError(f"on_infeasible must be one of {POLICIES}, "
                                f"got {on_infeasible!r}")
    status = np.asarray(rungs.solve("none", np.arange(units)), dtype=np.int8).copy()
    miss = np.flatnonzero(~_found(status))
    if len(miss) == 0 or on_infeasible == "none":
        return status
    pm = miss[rungs.has_positivity(miss)]
    if len(pm):
        ok = pm[_found(rungs.solve("positivity", pm))]
        status[ok] = QPStatus.RELAXED_POSITIVITY
    miss = np.flatnonzero(~_found(status) & (status != QPStatus.RELAXED_POSITIVITY))
    if len(miss) == 0:
        return status
    if on_infeasible == "raise":
        raise rungs.error(int(miss[0]))
    if on_infeasible == "stop":
        rungs.stop(miss)
        status[miss] = QPStatus.STOPPED
        return status
    found = _found(rungs.solve("rates", miss))
    status[miss[found]] = QPStatus.RELAXED_RATES
    if not found.all():                  # u = 0 satisfies the rung: a solver that stalled
        rungs.stop(miss[~found])
        status[miss[~found]] = QPStatus.STOPPED
    return status
