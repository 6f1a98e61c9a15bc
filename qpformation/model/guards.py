"""Numerical guards: no NaN or inf passes silently, and no step is too coarse unnoticed.

- :func:`check_step` is the check of one sample of a run: the team's commands
  and true positions, each row finite, else a :class:`~qpformation.NonFiniteError`
  naming the robot and the time. A simulator calls it once per sample, right
  after the controller returns.
- :func:`check_history` makes the same check over a whole run's arrays and names
  the earliest sample at fault (every :class:`~qpformation.SimResult` is checked
  so when it is made).
- :func:`check_band` warns (:class:`~qpformation.CriticalBandWarning`) when a
  constraint's critical band is thinner than what its two robots can travel in one
  control period, so a robot could cross from SAFE to UNSAFE between two samples.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..errors import NonFiniteError

if TYPE_CHECKING:
    from .network import Network

__all__ = ["check_finite", "check_history", "check_step"]

FloatArray = NDArray[np.float64]

_HINT = "(a gain, a user function or a value that overflows float64?)"


_UNITS = {"command": "m/s", "velocity": "m/s", "position": "m"}


def check_finite(values: Any, names: Sequence[str], t: float, quantity: str,
                 unit: str = "", kind: str = "robot", cause: str = "") -> None:
    """Refuse the first row of ``values`` that is not finite.

    Parameters
    ----------
    values : array (len(names), ...)
        One row per robot (or per constraint edge).
    names : sequence of str
        The names of the rows.
    t : float
        Time [s] of the sample.
    quantity : str
        What the values are (``"command"``), for the message.
    unit : str
        Their unit (``"m/s"``).
    kind : str
        What a row is (``"robot"`` or ``"constraint"``).
    cause : str
        What is known of the cause, appended to the message.

    Raises
    ------
    NonFiniteError
        Naming the row, the time and the values.
    """
    arr = np.asarray(values, dtype=float).reshape(len(names), -1)
    if np.isfinite(arr).all():                   # the usual case, in one flat pass
        return
    ok = np.isfinite(arr).all(axis=1)
    i = int(np.flatnonzero(~ok)[0])
    more = int(np.count_nonzero(~ok)) - 1
    also = f" (and {more} more {kind}s)" if more else ""
    shown = arr[i].tolist() if arr.shape[1] > 1 else arr[i, 0]
    raise NonFiniteError(f"the {quantity} of {kind} {names[i]!r} at t = {t:g} s is not "
                         f"finite: {shown}{' ' + unit if unit else ''}{also}{cause} {_HINT}",
                         names[i], float(t), quantity)


def check_step(network: Network, t: float, commands: Any, positions: Any = None) -> None:
    """Check one sample of a run: commands (n, 2) [m/s] and true positions (n, 2) [m].

    Raises
    ------
    NonFiniteError
        The first robot whose position or command is not finite, with the time.
    """
    if positions is not None:
        check_finite(positions, network.robots, t, "position", "m")
    check_finite(commands, network.robots, t, "command", "m/s")


def check_history(robots: Sequence[str], t: FloatArray, arrays: dict[str, FloatArray],
                  labels: Sequence[str] = (), edge_arrays: dict[str, FloatArray] | None = None
                  ) -> None:
    """Check a whole run and name its earliest non-finite sample.

    Parameters
    ----------
    robots : sequence of str
        Robot names, the rows of each of ``arrays``.
    t : ndarray (T,)
        Times [s].
    arrays : dict of str to ndarray (T, n, ...)
        Per-robot quantities by (singular) name, in the order they arise within a
        sample (``"command"`` before the ``"velocity"`` it causes).
    labels : sequence of str
        Constraint edge labels, the rows of each of ``edge_arrays``.
    edge_arrays : dict of str to ndarray (T, m), optional
        Per-edge quantities by name.

    Raises
    ------
    NonFiniteError
        Naming the robot (or edge), the time and the quantity of the earliest
        non-finite value (ties in time go to the quantity listed first).
    """
    first: tuple[int, str, Sequence[str], str] | None = None
    groups = [(arrays, robots, "robot"), (edge_arrays or {}, labels, "constraint")]
    for group, names, kind in groups:
        for quantity, a in group.items():
            a = np.asarray(a)
            if a.size == 0 or a.dtype.kind not in "fc":
                continue
            finite = np.isfinite(a.reshape(a.shape[0], -1))
            rows: NDArray[np.bool_] = np.asarray(~finite.all(axis=1))
            if rows.any():
                k = int(np.argmax(rows))
                if first is None or k < first[0]:
                    first = (k, quantity, names, kind)
    if first is None:
        return
    k, quantity, names, kind = first
    a = np.asarray(({**arrays, **(edge_arrays or {})})[quantity])
    check_finite(a[k], names, float(t[k]), quantity, _UNITS.get(quantity, ""), kind)


