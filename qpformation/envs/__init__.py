"""Multi-agent learning environments on the simulator (the ``envs`` extra).

:func:`parallel_env` makes a PettingZoo ``ParallelEnv`` of a scenario: one agent per
robot, each observing its own view and commanding its own velocity, optionally
through the QP safety filter as a shield. Install with ``pip install
"qpformation[envs]"`` (PettingZoo and Gymnasium); ``import qpformation`` never
imports them.
"""

from __future__ import annotations

try:
    import gymnasium  # noqa: F401
    import pettingzoo  # noqa: F401
except ImportError as exc:  # pragma: no cover - exercised without the extra
    from ..errors import MissingExtraError

    raise MissingExtraError(f"qpformation.envs needs PettingZoo and Gymnasium ({exc.name} is "
                            "missing): pip install \"qpformation[envs]\"") from exc

from .pettingzoo_ import FormationParallelEnv, default_reward, parallel_env

__all__ = ["FormationParallelEnv", "default_reward", "parallel_env"]
