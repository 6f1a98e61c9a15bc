"""The model (paper §II–IV): graphs, constraints, worlds, robots, faults, sensing, the scenario.

Everything a run is made of, and nothing that runs it: the formation control graph
and the constraint graph, the constraints and their regions, sphere worlds and
their navigation functions, the potentials, the robot models, the faults, what the
robots sense of each other (views, and the sensing a scenario asks for), the
scenario and its compiled :class:`Network`, and the built-in scenarios
(:mod:`.library`, ``qf.scenarios``).
"""

from __future__ import annotations

from .cars import CarLike, Unicycle
from .collisions import Collisions
from .constraints import Constraint, RangeConstraint, Region, ViewMargin, region
from .convex import ConvexConstraint
from .faults import Fail, Fault, SensorDropout, Slow, Stop
from .graphs import ConstraintGraph, FormationGraph, formation_graph_h
from .mixed import MixedTeam
from .modes import Mode
from .network import Network
from .obstacles import CollisionConstraint, ObstacleConstraint
from .robots import Kinematics, RobotModel, SingleIntegrator
from .scenario import Scenario
from .sensing import PerfectSensing, Sensing, SensorModel
from .views import Views, perfect_views
from .world import DEFAULT_KAPPA, NavigationFunction, SphereWorld, smallest_kappa

__all__ = [
    "DEFAULT_KAPPA",
    "CarLike",
    "CollisionConstraint",
    "Collisions",
    "Constraint",
    "ConstraintGraph",
    "ConvexConstraint",
    "Fail",
    "Fault",
    "FormationGraph",
    "Kinematics",
    "MixedTeam",
    "Mode",
    "NavigationFunction",
    "Network",
    "ObstacleConstraint",
    "PerfectSensing",
    "RangeConstraint",
    "Region",
    "RobotModel",
    "Scenario",
    "Sensing",
    "SensorDropout",
    "SensorModel",
    "SingleIntegrator",
    "Slow",
    "SphereWorld",
    "Stop",
    "Unicycle",
    "ViewMargin",
    "Views",
    "formation_graph_h",
    "perfect_views",
    "region",
    "smallest_kappa",
]
