"""The resource budget: how large a run, a sensor or a result file may be.

Sizes are checked up front, before anything is allocated or looped over, against
the module-level limits below; a request over a limit is refused with a
:class:`~qpformation.errors.ResourceLimitError` that gives the size asked for and
the limit. The limits are read when a check runs, so a program that needs more
may raise them::

    import qpformation as qf
    qf.limits.MEMORY_BUDGET = 16 * 2**30        # 16 GiB

Attributes
----------
MEMORY_BUDGET : int
    Largest memory [bytes] one run's arrays (the result, a sensor's latency
    buffer) or one result file's arrays may take: 4 GiB.
"""

from __future__ import annotations

__all__ = ["MEMORY_BUDGET", "format_bytes"]

MEMORY_BUDGET: int = 4 * 2**30
"""Largest memory [bytes] of one run's arrays or of one result file's arrays (4 GiB)."""


def format_bytes(n: float) -> str:
    """``n`` bytes in the largest binary unit that keeps it >= 1 (``'894 GiB'``)."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(n) < 1024 or unit == "PiB":
            return f"{n:.4g} {unit}"
        n /= 1024
    return f"{n:.4g} PiB"  # pragma: no cover
