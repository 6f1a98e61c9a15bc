"""The library's warnings, one tree rooted at :class:`QPFormationWarning`.

They are :mod:`qpformation.errors`' too (``__module__`` says so): import them from there.
"""

from __future__ import annotations

__all__ = [
    "CriticalBandWarning",
    "CriticalSetpointWarning",
    "QPFormationWarning",
    "SampledFixedPointWarning",
    "SensingRangeWarning",
    "UnsafeStartWarning",
    "WorkerDiedWarning",
]


class QPFormationWarning(UserWarning):
    """Root of the warnings this library emits.

    Examples
    --------
    >>> import warnings
    >>> import qpformation as qf
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore", qf.QPFormationWarning)   # silence them all
    ...     scenario = qf.scenarios.paper_line(duration=1.0)
    """


class UnsafeStartWarning(QPFormationWarning):
    """A robot starts inside the unsafe region of one of its constraints.

    Examples
    --------
    >>> import warnings
    >>> import qpformation as qf
    >>> f = qf.FormationGraph(lead="A", goal=(0.0, 5.0), edges=[("A", "B", (0.0, -1.0))])
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     s = qf.Scenario(formation=f, initial={"A": (0.0, 0.0), "B": (0.0, -1.7)},
    ...                     constraints=[qf.RangeConstraint("B", "A", radius=1.6,
    ...                                                     critical_radius=1.3)])
    >>> [type(w.message).__name__ for w in caught]
    ['UnsafeStartWarning']
    """


class CriticalBandWarning(QPFormationWarning):
    """A constraint's critical band is thinner than one control period's travel.

    Its robots can then cross from SAFE to UNSAFE between two samples, and the
    CRITICAL law (eq. 5) never acts; a smaller ``dt`` or a wider band avoids it.

    Examples
    --------
    >>> import warnings
    >>> import qpformation as qf
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     s = qf.scenarios.paper_line(radius=1.6, critical_radius=1.599, dt=0.5)
    >>> "CriticalBandWarning" in [type(w.message).__name__ for w in caught]
    True
    """


class SampledFixedPointWarning(QPFormationWarning):
    """The sampled filter's rows hold a constraint deeper inside than its critical band.

    With ``safety="sampled"`` a robot may move outwards on a row only while
    ``ĝ < g* = −2L·dt²·v²/γ``; where ``g*`` is below the constraint's threshold ``δ``,
    the filter holds the edge in its safe region and the team can crawl (a larger
    ``γ``, a smaller ``dt`` or a wider band avoids it).

    Examples
    --------
    >>> import qpformation as qf
    >>> issubclass(qf.errors.SampledFixedPointWarning, qf.QPFormationWarning)
    True
    """


class CriticalSetpointWarning(QPFormationWarning):
    """A formation set-point lies in a constraint's critical region, not its safe one.

    Examples
    --------
    >>> import warnings
    >>> import qpformation as qf
    >>> f = qf.FormationGraph(lead="A", goal=(0.0, 5.0), edges=[("A", "B", (0.0, -1.4))])
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     s = qf.Scenario(formation=f, initial={"A": (0.0, 0.0), "B": (0.0, -1.0)},
    ...                     constraints=[qf.RangeConstraint("B", "A", radius=1.6,
    ...                                                     critical_radius=1.3)])
    >>> [type(w.message).__name__ for w in caught]
    ['CriticalSetpointWarning']
    """


class SensingRangeWarning(QPFormationWarning):
    """A constraint's radius is beyond the robots' sensing range.

    Its two robots can then be within the constraint yet unseen by each other, and
    the constraint can be broken while each holds an old view of the other.

    Examples
    --------
    >>> import qpformation as qf
    >>> issubclass(qf.errors.SensingRangeWarning, qf.QPFormationWarning)
    True
    """


class WorkerDiedWarning(QPFormationWarning):
    """A worker process (local or Dask) died while it simulated some runs of a comparison.

    Its runs are run again, one at a time; a run whose worker dies every time becomes a
    failed row that says so. Nothing saved is lost.

    Examples
    --------
    >>> import qpformation as qf
    >>> issubclass(qf.errors.WorkerDiedWarning, qf.errors.QPFormationWarning)
    True
    """


for _cls in (QPFormationWarning, UnsafeStartWarning, CriticalBandWarning,
             SampledFixedPointWarning, CriticalSetpointWarning, SensingRangeWarning,
             WorkerDiedWarning):
    _cls.__module__ = "qpformation.errors"
