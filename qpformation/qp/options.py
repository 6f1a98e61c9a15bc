"""How each robot's QP is built: the options of the filter, checked once."""

from __future__ import annotations

from dataclasses import dataclass

from .. import _validate as v
from ..errors import InvalidInputError, InvalidTypeError

__all__ = ["FilterOptions", "SAFETY"]


#: The two conditions a filter can enforce (see the module docstring).
SAFETY = ("paper", "sampled")


@dataclass(frozen=True)
class FilterOptions:
    """How each robot's QP is built (see the module docstring).

    Parameters
    ----------
    gain : float
        ``k`` [1/s] of the SAFE law (eq. 3).
    safety : {"paper", "sampled"}
        The paper's ``ġ ≤ 0`` on active constraints, or the sampled-time condition.
    gamma : float
        ``γ ∈ (0, 1]`` of the sampled condition ``g(k+1) ≤ (1−γ)g(k)``
        [dimensionless].
    margin : float
        ``ε ≥ 0`` [m]: with ``safety="sampled"``, range constraints are kept with
        radius ``r − ε`` in each robot's view.
    give : float
        ``≥ 0`` [m]: with ``safety="sampled"``, the keeper (target) of a range
        constraint holds it with radius ``r − give`` (its constant adds to the
        margin's), leaving its source ``give`` of play
        (:meth:`~qpformation.Constraint.give_margin`).
    neighbour_motion : {"static", "estimate"}
        ``"static"``: ``b_c = 0`` (neighbour held still, the paper's ``ġ ≤ 0``).
        ``"estimate"``: ``b_c = −∂g/∂q_source · v̂_source``. ``safety="paper"`` only.
    recovery_rate : float
        ``κ`` [1/s]: a violated constraint gets ``b_c −= κ g_c`` (``safety="paper"``).
    feedforward : bool
        Add the leader's estimated velocity to ``u_nom`` (§III).
    slack_weight : float
        ``w`` [dimensionless] of the positivity slack when the QP is relaxed.

    Examples
    --------
    >>> from qpformation.qp import FilterOptions
    >>> FilterOptions(safety="sampled", margin=0.05).safety
    'sampled'
    """

    gain: float = 1.0
    safety: str = "paper"
    gamma: float = 0.5
    margin: float = 0.0
    neighbour_motion: str = "static"
    recovery_rate: float = 1.0
    feedforward: bool = False
    slack_weight: float = 1e4
    give: float = 0.0

    def __post_init__(self) -> None:
        v.real(self.gain, "gain", positive=True)
        v.real(self.recovery_rate, "recovery_rate", nonnegative=True)
        v.real(self.slack_weight, "slack_weight", positive=True)
        v.real(self.margin, "margin", nonnegative=True)
        v.real(self.give, "give", nonnegative=True)
        gm = v.real(self.gamma, "gamma", positive=True)
        if gm > 1:
            raise InvalidInputError(f"gamma (γ) must be in (0, 1], got {gm}")
        if not isinstance(self.feedforward, bool):
            raise InvalidTypeError(f"feedforward must be a bool, got {self.feedforward!r}")
        if self.safety not in SAFETY:
            raise InvalidInputError(f"safety must be 'paper' or 'sampled', got {self.safety!r}")
        if self.neighbour_motion not in ("static", "estimate"):
            raise InvalidInputError("neighbour_motion must be 'static' or 'estimate', got "
                                    f"{self.neighbour_motion!r}")
        if self.safety == "sampled" and self.neighbour_motion != "static":
            raise InvalidInputError(
                "neighbour_motion='estimate' applies to safety='paper' only: the sampled "
                "rows share each constraint between its two robots instead")
        if self.safety == "paper" and self.margin > 0:
            raise InvalidInputError("margin applies to safety='sampled' only")
        if self.safety == "paper" and self.give > 0:
            raise InvalidInputError("give applies to safety='sampled' only")
