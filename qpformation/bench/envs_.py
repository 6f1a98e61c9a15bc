"""``qpformation bench --envs``: the vector environment against M separate environments.

:func:`env_rows` steps ``M`` episodes of one scenario (the §VI line, ``R3`` stopped
1–3 s, 5 s long so that episodes end and autoreset within the timing) two ways, with
the same actions: as one :class:`~qpformation.envs.FormationVectorEnv` (one shield
call and one model step for all ``M``) and as ``gymnasium.vector.SyncVectorEnv`` of
``M`` :class:`~qpformation.envs.FormationGymEnv` (each stepped on its own), shield
on (``"sampled"``) and off, at ``M = 1, 64, 1024``, in one run, and prints the steps
per second of each and their ratio. The actions push the robots apart (the lead
north, ``R2`` south-east, ``R3`` east), so the shield has constraints to hold. Each
row also says whether the two gave the same observations and rewards bit for bit
over a few steps from the same seed.
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from ..envs import FormationGymEnv, FormationVectorEnv
from ..model.library import paper_line
from ..model.scenario import Scenario
from .laws import print_rows
from .timing import time_calls

__all__ = ["SIZES", "bench_actions", "env_rows", "env_scenario", "main"]

#: The numbers of environments ``M`` of the table.
SIZES = (1, 64, 1024)


def env_scenario() -> Scenario:
    """The benchmark's scenario: the §VI line, ``R3`` stopped 1–3 s, 5 s (100 steps)."""
    return paper_line(stop_start=1.0, stop_duration=2.0, duration=5.0)


def bench_actions(num_envs: int) -> np.ndarray:
    """The actions (M, 3, 2) [m/s] of every step: the lead north, R2 south-east, R3 east."""
    one = np.array([[0.0, 0.2], [0.14, -0.14], [0.2, 0.0]])
    return np.broadcast_to(one, (num_envs, 3, 2)).copy()


def _same(vec: Any, sync: Any, actions: np.ndarray, steps: int) -> bool:
    a, b = vec.reset(seed=0)[0], sync.reset(seed=0)[0]
    same = bool(np.array_equal(a, b))
    for _ in range(steps):
        x, y = vec.step(actions), sync.step(actions)
        same = same and all(np.array_equal(p, q) for p, q in zip(x[:4], y[:4]))
    return same


def env_rows(sizes: Sequence[int] = SIZES, shields: Sequence[str | None] = ("sampled", None),
             *, repeats: int = 3, min_time: float = 0.2, check_steps: int = 3
             ) -> list[dict[str, Any]]:
    """Steps per second of the vector environment and of ``M`` separate ones, per row.

    Parameters
    ----------
    sizes : sequence of int
        The numbers of environments ``M``.
    shields : sequence of {"sampled", "paper", None}
        The shields to time.
    repeats : int
        Timed rounds (the median per step is kept; :func:`~.timing.time_calls`, the
        two alternated so that load hits both alike).
    min_time : float
        Least wall time [s] of one timed batch of steps.
    check_steps : int
        Steps over which the two are compared, from ``reset(seed=0)``.

    Returns
    -------
    list of dict
        One row per ``M`` and shield: ``"separate [steps/s]"`` and ``"vector
        [steps/s]"`` (environment steps per second: ``M`` per call), their
        ``"ratio"`` (target ≥ 10 at ``M = 1024``) and ``"equal"``.
    """
    sc = env_scenario()
    rows = []
    for M in sizes:
        actions = bench_actions(M)
        for shield in shields:
            vec, sync = _pair(sc, M, shield)
            same = _same(vec, sync, actions, check_steps)
            vec, sync = _pair(sc, M, shield)
            vec.reset(seed=0)
            sync.reset(seed=0)
            t_vec, t_sync = time_calls([_stepper(vec, actions), _stepper(sync, actions)],
                                       repeats, min_time, statistics.median)
            rows.append({
                "M": str(M), "shield": shield or "none",
                "separate [steps/s]": M / t_sync, "vector [steps/s]": M / t_vec,
                "ratio": t_sync / t_vec, "target": "ratio >= 10 at M = 1024",
                "equal": "bit for bit" if same else "DIFFERENT",
            })
    return rows


def _pair(sc: Scenario, M: int, shield: str | None) -> tuple[Any, Any]:
    """A fresh vector environment of ``M`` episodes and ``M`` separate ones."""
    vec = FormationVectorEnv(M, sc, shield)
    sync = gym.vector.SyncVectorEnv([lambda: FormationGymEnv(sc, shield) for _ in range(M)])
    return vec, sync


def _stepper(env: Any, actions: np.ndarray) -> Callable[[], Any]:
    return lambda: env.step(actions)


def main(sizes: Sequence[int] = SIZES) -> list[dict[str, Any]]:
    """Print and return :func:`env_rows`."""
    rows = env_rows(sizes)
    print_rows(rows, "M episodes: one FormationVectorEnv against SyncVectorEnv of M "
                     "FormationGymEnv (environment steps per second, same run):")
    return rows
