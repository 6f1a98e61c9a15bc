"""Team controllers: the closed-form switched law, the QP safety filter, the central QP."""

from ..model.views import Views, perfect_views
from .base import Controller, ControlOutput, control_step
from .central import CentralisedQP
from .closed_form import ClosedFormSwitching
from .qp_filter import QPSafetyFilter
from .registry import controller_names, make_controller, register_controller

__all__ = ["CentralisedQP", "ClosedFormSwitching", "ControlOutput", "Controller",
           "QPSafetyFilter", "Views", "control_step", "controller_names", "make_controller",
           "perfect_views", "register_controller"]
