"""The one timer of the benchmarks: per-call wall time, several functions timed in alternation."""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["time_call", "time_calls"]


def time_calls(fns: Sequence[Callable[[], Any]], repeats: int, min_time: float,
               statistic: Callable[[list[float]], float] = min) -> list[float]:
    """Wall time [s] of one call of each function, taken in alternation, so load hits all alike.

    Each function is called once to warm up, once to size its batch (``inner`` calls
    lasting about ``min_time`` [s]); then ``repeats`` rounds time one batch of each in
    turn. The result per function is ``statistic`` (``min`` or ``statistics.median``)
    of its per-call times.
    """
    def batch(fn: Callable[[], Any]) -> Callable[[], float]:
        fn()
        t0 = time.perf_counter()
        fn()
        inner = max(1, int(min_time / max(time.perf_counter() - t0, 1e-7)))

        def run() -> float:
            t = time.perf_counter()
            for _ in range(inner):
                fn()
            return (time.perf_counter() - t) / inner
        return run

    runs = [batch(f) for f in fns]
    samples: list[list[float]] = [[] for _ in fns]
    for _ in range(max(int(repeats), 1)):
        for i, r in enumerate(runs):
            samples[i].append(r())
    return [float(statistic(s)) if s else math.nan for s in samples]


def time_call(fn: Callable[[], Any], repeats: int, min_time: float = 0.05) -> float:
    """Median wall time [s] of a call of ``fn`` over ``repeats`` batches (``min_time`` [s] all)."""
    return time_calls([fn], repeats, min_time / max(int(repeats), 1), statistics.median)[0]
