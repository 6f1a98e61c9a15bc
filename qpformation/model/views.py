"""What every robot knows at one control instant: its own position, its views of the others."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .. import _validate as v
from .network import Network

__all__ = ["Views", "perfect_views"]


FloatArray = NDArray[np.float64]


@v.checked_arguments
@dataclass(frozen=True)
class Views:
    """What every robot knows at one control instant.

    Attributes
    ----------
    t : float
        Time [s].
    own : ndarray (n, 2)
        Each robot's own (reference-point) position [m].
    leader : ndarray (n, 2)
        Each follower's view of its leader's position [m] (the lead: its own row).
    source : ndarray (m, 2)
        For each constraint edge, the target's view of the source's position [m].
    leader_velocity : ndarray (n, 2) or None
        Each follower's estimate of its leader's velocity [m/s] (feedforward).
    source_velocity : ndarray (m, 2) or None
        Each target's estimate of its source's velocity [m/s].
    target : ndarray (m, 2) or None
        For each constraint edge, the source's view of the target's position [m]
        (what a controller that shares each constraint between its two robots
        needs; see ``QPSafetyFilter(safety="sampled")``).
    leader_seen : ndarray of bool (n,) or None
        Whether each follower's view of its leader is fresh at this instant (False:
        the view is an older one, held because the leader was beyond the sensing
        range, the message was lost, or a sensing fault was on); the lead's row is
        True. None: every view is fresh (a sensor that does not say).
    source_seen, target_seen : ndarray of bool (m,) or None
        The same for ``source`` and ``target``.
    heading : ndarray (n,) or None
        Each robot's own heading [rad] (robots that turn: unicycles, cars; what the
        sampled filter needs to keep a car's command inside its steering cone). None:
        the model has none.

    Notes
    -----
    Every array is a read-only view (``flags.writeable`` is False): a controller, a
    ``nominal`` callable or a :class:`~qpformation.FormationEnv` user cannot move the
    robots or change what the sensor holds by writing into what it was shown; an
    assignment into one raises numpy's ``ValueError: assignment destination is
    read-only``, and ``views.own.copy()`` gives an array of one's own.

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.0]]))
    >>> views.leader.tolist(), views.own.flags.writeable
    ([[0.0, 0.0], [0.0, 0.0], [0.0, -1.0]], False)
    """

    t: float
    own: FloatArray
    leader: FloatArray
    source: FloatArray
    leader_velocity: FloatArray | None = None
    source_velocity: FloatArray | None = None
    target: FloatArray | None = None
    leader_seen: NDArray[np.bool_] | None = None
    source_seen: NDArray[np.bool_] | None = None
    target_seen: NDArray[np.bool_] | None = None
    heading: FloatArray | None = None

    def __post_init__(self) -> None:
        for name in _ARRAYS:
            a = getattr(self, name)
            if a is not None:
                ro = np.asarray(a).view()
                ro.flags.writeable = False
                object.__setattr__(self, name, ro)

    def seen(self) -> dict[str, NDArray[np.bool_]]:
        """The freshness flags the sensor gave, by ``SimResult.info`` key.

        ``{"seen_leader": (n,), "seen_source": (m,), "seen_target": (m,)}`` for the
        flags that are not None (an empty dict for a sensor that gives none).
        """
        flags = (("seen_leader", self.leader_seen), ("seen_source", self.source_seen),
                 ("seen_target", self.target_seen))
        return {key: val for key, val in flags if val is not None}


_ARRAYS = ("own", "leader", "source", "leader_velocity", "source_velocity", "target",
           "leader_seen", "source_seen", "target_seen", "heading")


def perfect_views(network: Network, positions: FloatArray, t: float = 0.0,
                  velocities: FloatArray | None = None, headings: FloatArray | None = None
                  ) -> Views:
    """Views of perfect, instantaneous sensing from true positions (n, 2) [m].

    ``velocities`` (n, 2) [m/s], if given, are the robots' true velocities, seen
    exactly by their followers and constraint targets; ``headings`` (n,) [rad], if
    given, each robot's own heading.

    Examples
    --------
    >>> import numpy as np
    >>> import qpformation as qf
    >>> from qpformation.model import perfect_views
    >>> net = qf.scenarios.paper_line().network
    >>> views = perfect_views(net, np.array([[0.0, 0.0], [0.0, -1.0], [0.0, -2.0]]), t=3.0)
    >>> views.t, views.source.tolist()
    (3.0, [[0.0, -1.0], [0.0, -2.0]])
    """
    lv = sv = None
    if velocities is not None:
        vel = np.asarray(velocities)
        lv = vel.take(network.leader, axis=0)
        sv = vel.take(network.source, axis=0)
    q = np.asarray(positions)
    return Views(float(t), positions, q.take(network.leader, axis=0),
                 q.take(network.source, axis=0), lv, sv, q.take(network.target, axis=0),
                 heading=headings)
