"""Team controllers: the closed-form switched law, the QP safety filter, the central QP, ORCA.

Each follows the :class:`Controller` protocol: ``reset(network, dt)`` before a run,
then ``compute(network, views, nominal=None)`` per step, returning a
:class:`ControlOutput`. :data:`~.registry.CONTROLLERS` names them as experiment
files do.
"""

from ..model.views import Views, perfect_views
from .base import Controller, ControlOutput, control_step
from .central import CentralisedQP
from .closed_form import ClosedFormSwitching
from .orca_ import OrcaController
from .qp_filter import QPSafetyFilter
from .registry import CONTROLLERS, controller_names, make_controller, register_controller

__all__ = ["CONTROLLERS", "CentralisedQP", "ClosedFormSwitching", "ControlOutput",
           "Controller", "OrcaController", "QPSafetyFilter", "Views", "control_step",
           "controller_names", "make_controller", "perfect_views", "register_controller"]
