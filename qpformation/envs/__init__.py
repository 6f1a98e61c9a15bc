"""Learning environments on the simulator (the ``envs`` extra): Gymnasium and PettingZoo.

- :class:`FormationGymEnv` (``make("formation-v0", ...)``): one scenario's team as a
  Gymnasium environment, the team's commands one ``Box`` action, a per-step ``cost``
  in ``info``, optionally shielded by the QP safety filter.
- :class:`FormationVectorEnv` (``make("formation-vector-v0", num_envs=M, ...)``): ``M``
  episodes as a ``gymnasium.vector.VectorEnv`` stepped in one call through the batch
  simulator, with autoreset.
- :func:`parallel_env` (``make("formation-parallel-v0", ...)``): a PettingZoo
  ``ParallelEnv``, one agent per robot.

Observations, rewards, costs and ends are those of :mod:`.task`; the guide is
``docs/envs.md``. Importing this package registers ``qpformation/Formation-v0`` with
Gymnasium (``gymnasium.make("qpformation/Formation-v0", scenario=...)``, and
``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")`` for the
vectorised form; ``gymnasium.make("qpformation.envs:qpformation/Formation-v0")``
imports it first). Install with ``pip install "qpformation[envs]"`` (PettingZoo and
Gymnasium); ``import qpformation`` never imports them.
"""

from __future__ import annotations

from typing import Any

try:
    import gymnasium
    import pettingzoo  # noqa: F401
except ImportError as exc:  # pragma: no cover - exercised without the extra
    from ..errors import MissingExtraError

    raise MissingExtraError(f"qpformation.envs needs PettingZoo and Gymnasium ({exc.name} is "
                            "missing): pip install \"qpformation[envs]\"") from exc

from ..errors import InvalidInputError
from .gym_ import FormationGymEnv
from .pettingzoo_ import FormationParallelEnv, default_reward, parallel_env
from .task import SCENARIOS, Task, scenario_of
from .vector_ import FormationVectorEnv

__all__ = ["ENV_IDS", "GYMNASIUM_ID", "SCENARIOS", "FormationGymEnv", "FormationParallelEnv",
           "FormationVectorEnv", "Task", "default_reward", "make", "parallel_env"]

#: The id under which the Gymnasium environment is registered.
GYMNASIUM_ID = "qpformation/Formation-v0"
#: The environments :func:`make` makes, by id.
ENV_IDS: dict[str, Any] = {"formation-v0": FormationGymEnv,
                           "formation-vector-v0": FormationVectorEnv,
                           "formation-parallel-v0": parallel_env}

if GYMNASIUM_ID not in gymnasium.registry:
    gymnasium.register(id=GYMNASIUM_ID, entry_point="qpformation.envs.gym_:FormationGymEnv",
                       vector_entry_point="qpformation.envs.vector_:FormationVectorEnv")


def make(env_id: str = "formation-v0", **kwargs: Any) -> Any:
    """An environment by id.

    Parameters
    ----------
    env_id : {"formation-v0", "formation-vector-v0", "formation-parallel-v0"}
        :class:`FormationGymEnv`, :class:`FormationVectorEnv` (``num_envs=M``) or
        :func:`parallel_env`.
    **kwargs
        Their keyword arguments (``scenario=``, ``shield=``, ...); ``scenario`` may
        name a built-in scenario for each (with ``scenario_options``).

    Raises
    ------
    InvalidInputError
        An unknown id (the message lists the known ones).

    Examples
    --------
    >>> import qpformation.envs
    >>> env = qpformation.envs.make("formation-v0", scenario="paper_line", shield="sampled")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape, env.action_space.shape
    ((3, 12), (3, 2))
    """
    if env_id not in ENV_IDS:
        raise InvalidInputError(f"qpformation.envs.make: unknown environment id {env_id!r}; "
                                f"the ids are {', '.join(ENV_IDS)}")
    if env_id == "formation-parallel-v0":            # parallel_env takes a Scenario
        kwargs["scenario"] = scenario_of(kwargs.pop("scenario", "paper_line"),
                                         kwargs.pop("scenario_options", None), "make")
    return ENV_IDS[env_id](**kwargs)
