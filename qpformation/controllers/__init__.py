"""Team controllers: the closed-form switched law and the QP safety filter."""

from .base import Controller, ControlOutput, Views, control_step, perfect_views
from .closed_form import ClosedFormSwitching
from .qp_filter import QPSafetyFilter
from .registry import controller_names, make_controller, register_controller

__all__ = ["ClosedFormSwitching", "ControlOutput", "Controller", "QPSafetyFilter", "Views",
           "control_step", "controller_names", "make_controller", "perfect_views",
           "register_controller"]
