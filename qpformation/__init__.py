"""qpformation: formation control with configuration-space constraints.

Cooperative leader-following (Pereira, Das, Kumar and Campos, IROS 2003): the
paper's closed-form switched potential-field law and a per-robot QP safety filter,
on one simulator.

The front holds what a run needs: the model (graphs, constraints, worlds, robots,
faults, sensing, the scenario), the three controllers, the simulator and its
result, the low-level stepper (``FormationEnv``), and the errors users catch. The
rest is in the layers, each a subpackage: :mod:`qpformation.model`,
:mod:`qpformation.laws`, :mod:`qpformation.qp`, :mod:`qpformation.controllers`,
:mod:`qpformation.sim`, :mod:`qpformation.analysis` (``qf.metrics``, ``qf.plot``),
:mod:`qpformation.experiment`, :mod:`qpformation.envs` (``qf.envs``: the Gymnasium,
vectorised and PettingZoo environments); every error and warning is in
:mod:`qpformation.errors` and the built-in scenarios in ``qf.scenarios``.
"""

from __future__ import annotations

from . import _signals

_signals.guard_startup()  # the command: Ctrl-C during these imports is one line, exit 130

import logging as _logging

from . import errors as errors
from . import qp as qp
from ._version import __version__
from .analysis import metrics as metrics
from .controllers import CentralisedQP, ClosedFormSwitching, QPSafetyFilter
from .errors import InfeasibleQP, InvalidInputError, QPFormationError, QPFormationWarning
from .model import (
    CarLike,
    CollisionConstraint,
    Collisions,
    Constraint,
    ConstraintGraph,
    ConvexConstraint,
    Fail,
    Fault,
    FormationGraph,
    MixedTeam,
    Mode,
    NavigationFunction,
    ObstacleConstraint,
    PerfectSensing,
    RangeConstraint,
    Scenario,
    Sensing,
    SensorDropout,
    SingleIntegrator,
    Slow,
    SphereWorld,
    Stop,
    Unicycle,
)
from .model import library as scenarios  # noqa: F401  (qf.scenarios)
from .sim import FormationEnv, SimResult, simulate, simulate_batch, simulate_batch_iter

# The library logs through ``logging.getLogger("qpformation")`` and shows nothing of
# its own: an application (the command line's -v) decides what is shown.
_logging.getLogger(__name__).addHandler(_logging.NullHandler())

__all__ = [
    "CarLike",
    "CentralisedQP",
    "ClosedFormSwitching",
    "CollisionConstraint",
    "Collisions",
    "Constraint",
    "ConstraintGraph",
    "ConvexConstraint",
    "Fail",
    "Fault",
    "FormationEnv",
    "FormationGraph",
    "InfeasibleQP",
    "InvalidInputError",
    "MixedTeam",
    "Mode",
    "NavigationFunction",
    "ObstacleConstraint",
    "PerfectSensing",
    "QPFormationError",
    "QPFormationWarning",
    "QPSafetyFilter",
    "RangeConstraint",
    "Scenario",
    "Sensing",
    "SensorDropout",
    "SimResult",
    "SingleIntegrator",
    "Slow",
    "SphereWorld",
    "Stop",
    "Unicycle",
    "__version__",
    "simulate",
    "simulate_batch",
    "simulate_batch_iter",
]

_LAZY = {"plot": "qpformation.analysis.plot", "experiment": "qpformation.experiment",
         "envs": "qpformation.envs"}


def __getattr__(name: str):  # type: ignore[no-untyped-def]
    """Import the heavier layers on first use.

    ``plot`` (matplotlib), ``experiment`` (its figures and report), and ``envs``
    (PettingZoo and Gymnasium, the ``envs`` extra). The rest of the package is
    reached through its layers (``qf.errors``, ``qf.qp``, ``qf.metrics``,
    ``qf.scenarios``, ``qpformation.model``, ``qpformation.controllers``,
    ``qpformation.sim``).
    """
    if name in _LAZY:
        import importlib

        return importlib.import_module(_LAZY[name])
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
