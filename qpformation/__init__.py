"""qpformation: formation control with configuration-space constraints.

Cooperative leader-following (Pereira, Das, Kumar and Campos, IROS 2003): the
paper's closed-form switched potential-field law and a per-robot QP safety filter,
on one simulator.
"""

from __future__ import annotations

from ._version import __version__  # first: the modules below read it

# isort: split
from . import limits, qp
from .analysis import metrics
from .controllers import (
    ClosedFormSwitching,
    Controller,
    ControlOutput,
    Views,
    control_step,
)
from .controllers.central import CentralisedQP
from .controllers.qp_filter import QPSafetyFilter
from .errors import (
    BackendNotAvailable,
    BatchError,
    ClusterError,
    ConditionOneError,
    ConstraintFunctionError,
    ConstraintFunctionTypeError,
    CriticalBandWarning,
    CriticalSetpointWarning,
    ExperimentError,
    GraphError,
    InfeasibleQP,
    InvalidInputError,
    InvalidTypeError,
    MissingExtraError,
    NavigationFunctionError,
    NonFiniteError,
    OutputFolderError,
    QPFormationError,
    QPFormationWarning,
    ResourceLimitError,
    ResultFileError,
    RunEndedError,
    SensingRangeWarning,
    SolverError,
    UnsafeStartWarning,
)
from .model import guards
from .model import library as scenarios
from .model.cars import CarLike, Unicycle
from .model.constraints import Constraint, RangeConstraint, Region, ViewMargin, region
from .model.convex import ConvexConstraint
from .model.faults import Fail, Fault, SensorDropout, Slow, Stop
from .model.graphs import ConstraintGraph, FormationGraph, formation_graph_h
from .model.modes import Mode
from .model.network import Network
from .model.obstacles import CollisionConstraint, ObstacleConstraint
from .model.robots import RobotModel, SingleIntegrator
from .model.scenario import Scenario
from .model.sensing import PerfectSensing, Sensing
from .model.world import DEFAULT_KAPPA, NavigationFunction, SphereWorld, smallest_kappa
from .sim.batch import simulate_batch, simulate_batch_iter
from .sim.result import SimResult
from .sim.run import simulate
from .sim.stepped import FormationEnv

__all__ = [
    "BackendNotAvailable",
    "BatchError",
    "ClusterError",
    "CarLike",
    "CentralisedQP",
    "ClosedFormSwitching",
    "CollisionConstraint",
    "ConditionOneError",
    "Constraint",
    "ConstraintFunctionError",
    "ConstraintFunctionTypeError",
    "ConstraintGraph",
    "ControlOutput",
    "Controller",
    "ConvexConstraint",
    "CriticalBandWarning",
    "CriticalSetpointWarning",
    "ExperimentError",
    "Fail",
    "Fault",
    "FormationEnv",
    "FormationGraph",
    "GraphError",
    "InfeasibleQP",
    "InvalidInputError",
    "InvalidTypeError",
    "MissingExtraError",
    "Mode",
    "NavigationFunction",
    "NavigationFunctionError",
    "Network",
    "NonFiniteError",
    "ObstacleConstraint",
    "OutputFolderError",
    "PerfectSensing",
    "QPFormationError",
    "QPFormationWarning",
    "QPSafetyFilter",
    "RangeConstraint",
    "ResourceLimitError",
    "ResultFileError",
    "RunEndedError",
    "SensingRangeWarning",
    "Region",
    "RobotModel",
    "Scenario",
    "SensorDropout",
    "Sensing",
    "SimResult",
    "SingleIntegrator",
    "Slow",
    "SphereWorld",
    "SolverError",
    "Stop",
    "Unicycle",
    "UnsafeStartWarning",
    "ViewMargin",
    "Views",
    "DEFAULT_KAPPA",
    "__version__",
    "control_step",
    "formation_graph_h",
    "guards",
    "limits",
    "qp",
    "region",
    "scenarios",
    "experiment",
    "metrics",
    "plot",
    "simulate",
    "simulate_batch",
    "simulate_batch_iter",
    "smallest_kappa",
]

_LAZY = ("experiment", "plot", "envs")


def __getattr__(name: str):  # type: ignore[no-untyped-def]
    """Import the heavier modules on first use.

    ``plot`` and ``experiment`` (matplotlib), and ``envs`` (PettingZoo and Gymnasium,
    the ``envs`` extra; not in ``__all__``, so ``import *`` never imports them).
    """
    if name in _LAZY:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
